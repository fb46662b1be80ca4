"""Read a roundview MCAP file with the official Python mcap reader: every record with CRC
validation, every message decoded by mcap-protobuf-support from the file's own schemas, and
the foxglove.SceneUpdate messages decoded again with Foxglove's published descriptors
(foxglove-schemas-protobuf). Prints what it found as JSON.

usage: python mcap_read.py FILE.mcap
"""
import json
import math
import sys

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LocationFixes_pb2 import LocationFixes
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

counts = {}
decoded = 0
scene_entities = 0
rows = 0
mismatches = 0
first_frame = None
tracks_meta = None
levelx_header = None
levelx_rows = 0
levelx_bad_lines = 0
unlabelled = 0
tf_roots = []
entity_frames = set()
image_format = None
image_is_png = False
fixes = 0
fix_positions = []
grid = None
speed_mismatches = 0
last_speeds = {}
lanelet2 = None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, decoder_factories=[DecoderFactory()], validate_crcs=True)
    summary = reader.get_summary()
    header = reader.get_header()
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    attachments = [(a.name, a.media_type, len(a.data)) for a in reader.iter_attachments()]
    last_positions = {}
    for schema, channel, message, proto in reader.iter_decoded_messages(log_time_order=True):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        decoded += 1
        assert message.log_time == message.publish_time
        if channel.topic == "/round/tracks":
            rows += len(proto.track_id)
            if first_frame is None:
                first_frame = {
                    "frame": proto.frame,
                    "log_time": message.log_time,
                    "track_id": list(proto.track_id)[:3],
                    "x_center": list(proto.x_center)[:3],
                }
            last_positions = {t: (x, y) for t, x, y in zip(proto.track_id, proto.x_center, proto.y_center)}
            last_speeds = {t: math.hypot(vx, vy) for t, vx, vy in zip(proto.track_id, proto.x_velocity, proto.y_velocity)}
        elif channel.topic == "/round/speeds":
            seen_ids = [u.track_id for u in proto.road_users]
            if sorted(seen_ids) != sorted(last_speeds):
                speed_mismatches += 1
            for user in proto.road_users:
                if abs(user.speed_mps - last_speeds.get(user.track_id, -1.0)) > 1e-4 * max(1.0, user.speed_mps):
                    speed_mismatches += 1
        elif channel.topic == "/round/tracks_meta":
            tracks_meta = {"tracks": len(proto.track_id), "classes": sorted(set(proto.classes if hasattr(proto, "classes") else getattr(proto, "class")))}
        elif channel.topic == "/levelx/files":
            levelx_header = proto.tracks_header.decode().rstrip("\r\n").split(",")
        elif channel.topic == "/levelx/tracks":
            levelx_rows += len(proto.row)
            for line in proto.line:
                if len(line.decode().rstrip("\r\n").split(",")) != len(levelx_header):
                    levelx_bad_lines += 1
        elif channel.topic == "/scene/road_users" and levelx_header is not None:
            scene_entities += len(SceneUpdate.FromString(message.data).entities)
        elif channel.topic == "/tf":
            tree = FrameTransforms.FromString(message.data)
            children = {t.child_frame_id for t in tree.transforms}
            tf_roots = sorted({t.parent_frame_id for t in tree.transforms} - children)
        elif channel.topic == "/map/location_fixes":
            for fix in LocationFixes.FromString(message.data).fixes:
                fixes += 1
                if fixes % 97 == 0:
                    fix_positions.append((fix.latitude, fix.longitude))
        elif channel.topic == "/map/background":
            image = CompressedImage.FromString(message.data)
            image_format = image.format
            image_is_png = image.data[:8] == b"\x89PNG\r\n\x1a\n"
        elif channel.topic == "/map/ground":
            g = Grid.FromString(message.data)
            grid_rows = len(g.data) // g.row_stride
            grid = {
                "frame_id": g.frame_id,
                "width_m": g.column_count * g.cell_size.x,
                "height_m": grid_rows * g.cell_size.y,
                "origin": [g.pose.position.x, g.pose.position.y],
                "fields": sorted(f.name for f in g.fields),
                "complete": len(g.data) == grid_rows * g.row_stride and g.row_stride == g.column_count * g.cell_stride,
            }
        elif channel.topic == "/map/lanelet2":
            scene = SceneUpdate.FromString(message.data)
            points = [p for e in scene.entities for line in e.lines for p in line.points]
            lanelet2 = {
                "entities": len(scene.entities),
                "without_way": sum(1 for e in scene.entities if "way" not in {kv.key for kv in e.metadata}),
                "frames": sorted({e.frame_id for e in scene.entities}),
                "extent": [min(p.x for p in points), max(p.x for p in points),
                           min(p.y for p in points), max(p.y for p in points)],
            }
        elif channel.topic == "/scene/road_users":
            scene = SceneUpdate.FromString(message.data)
            scene_entities += len(scene.entities)
            for entity in scene.entities:
                entity_frames.add(entity.frame_id)
                keys = {kv.key for kv in entity.metadata}
                if not entity.texts or entity.texts[0].text != entity.id or "class" not in keys:
                    unlabelled += 1
                x, y = last_positions.get(int(entity.id), (None, None))
                cube = entity.cubes[0]
                if entity.frame_id != "map" or x is None or abs(cube.pose.position.x - x) > 1e-9 or abs(cube.pose.position.y - y) > 1e-9:
                    mismatches += 1

def metres(a, b):
    """Great-circle distance between two (lat, lon) in degrees, m."""
    la1, lo1, la2, lo2 = map(math.radians, (a[0], a[1], b[0], b[1]))
    h = math.sin((la2 - la1) / 2) ** 2 + math.cos(la1) * math.cos(la2) * math.sin((lo2 - lo1) / 2) ** 2
    return 2 * 6371000 * math.asin(math.sqrt(h))


meta = metadata.get("round.recording_meta", {})
far = None
if fix_positions and "latLocation" in meta:
    here = (float(meta["latLocation"]), float(meta["lonLocation"]))
    far = max(metres(here, p) for p in fix_positions)
print(json.dumps({
    "lanelet2": lanelet2,
    "location_fixes": fixes,
    "farthest_fix_m": far,
    "profile": header.profile,
    "library": header.library,
    "counts": counts,
    "decoded": decoded,
    "rows": rows,
    "scene_entities": scene_entities,
    "scene_mismatches": mismatches,
    "first_frame": first_frame,
    "tracks_meta": tracks_meta,
    "unlabelled_entities": unlabelled,
    "tf_roots": tf_roots,
    "entity_frames": sorted(entity_frames),
    "image_format": image_format,
    "image_is_png": image_is_png,
    "grid": grid,
    "speed_mismatches": speed_mismatches,
    "levelx_columns": levelx_header,
    "levelx_rows": levelx_rows,
    "levelx_bad_lines": levelx_bad_lines,
    "metadata": metadata,
    "attachments": attachments,
    "chunk_compression": sorted({c.compression for c in summary.chunk_indexes}),
    "message_index_chunks": sum(1 for c in summary.chunk_indexes if c.message_index_offsets),
}))
