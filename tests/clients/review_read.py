"""Read a replay's review MCAP (`roundview replay -o x.mcap`) with the official Python mcap
reader: every record with CRC validation, the Foxglove messages decoded with Foxglove's
published descriptors (foxglove-schemas-protobuf), the JSON topics parsed. Prints what it
found as JSON: the frame tree's roots and the frames of the entities, the predictions'
entities and their primitives, the modes' probabilities, the last running RMSE per
predictor, the background image and the ground grid.

usage: python review_read.py FILE.mcap
"""
import json
import sys

from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.Grid_pb2 import Grid
from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from mcap.reader import make_reader

counts = {}
tf_roots = []
entity_frames = set()
predictions = 0
prediction_entities_without = {"loops": 0, "lifetime": 0, "label": 0, "track_id": 0}
loops = 0
loop_points = set()
unlabelled_road_users = 0
modes_messages = 0
bad_probabilities = 0
unsorted_modes = 0
last_rmse = {}
image_is_png = False
grid = None
schemas = {}
lanelet2_entities = None
with open(sys.argv[1], "rb") as f:
    reader = make_reader(f, validate_crcs=True)
    summary = reader.get_summary()
    metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        schemas[channel.topic] = (schema.name, schema.encoding, channel.message_encoding)
        data = message.data
        if channel.topic == "/tf":
            tree = FrameTransforms.FromString(data)
            children = {t.child_frame_id for t in tree.transforms}
            tf_roots = sorted({t.parent_frame_id for t in tree.transforms} - children)
        elif channel.topic == "/scene/road_users":
            for entity in SceneUpdate.FromString(data).entities:
                entity_frames.add(entity.frame_id)
                keys = {kv.key for kv in entity.metadata}
                if not entity.texts or entity.texts[0].text != entity.id or "class" not in keys:
                    unlabelled_road_users += 1
        elif channel.topic == "/map/lanelet2":
            lanelet2_entities = len(SceneUpdate.FromString(data).entities)
        elif channel.topic == "/prediction/scene":
            for entity in SceneUpdate.FromString(data).entities:
                predictions += 1
                entity_frames.add(entity.frame_id)
                kinds = [line.type for line in entity.lines]
                n = kinds.count(LinePrimitive.LINE_LOOP)
                loops += n
                for line in entity.lines:
                    if line.type == LinePrimitive.LINE_LOOP:
                        loop_points.add(len(line.points))
                if n == 0:
                    prediction_entities_without["loops"] += 1
                if entity.lifetime.seconds == 0 and entity.lifetime.nanos == 0:
                    prediction_entities_without["lifetime"] += 1
                if not entity.texts:
                    prediction_entities_without["label"] += 1
                if not any(kv.key == "track_id" and kv.value == entity.id for kv in entity.metadata):
                    prediction_entities_without["track_id"] += 1
        elif channel.topic == "/prediction/modes":
            modes_messages += 1
            for ego in json.loads(data)["egos"]:
                if abs(sum(ego["probabilities"]) - 1.0) > 1e-3:
                    bad_probabilities += 1
                p = [m["probability"] for m in ego["modes"]]
                if p != sorted(p, reverse=True):
                    unsorted_modes += 1
        elif channel.topic == "/metrics/rmse":
            rmse = json.loads(data)
            for role in ("predictor", "baseline"):
                last_rmse[rmse[role]["name"]] = rmse[role]["running_m"]
        elif channel.topic == "/map/background":
            image_is_png = CompressedImage.FromString(data).data[:8] == b"\x89PNG\r\n\x1a\n"
        elif channel.topic == "/map/ground":
            g = Grid.FromString(data)
            rows = len(g.data) // g.row_stride
            grid = {
                "frame_id": g.frame_id,
                "columns": g.column_count,
                "rows": rows,
                "cell_m": g.cell_size.x,
                "origin": [g.pose.position.x, g.pose.position.y],
                "fields": sorted(f.name for f in g.fields),
                "complete": len(g.data) == rows * g.row_stride and g.row_stride == g.column_count * g.cell_stride,
            }
print(json.dumps({
    "counts": counts,
    "schemas": schemas,
    "metadata": metadata,
    "tf_roots": tf_roots,
    "entity_frames": sorted(entity_frames),
    "unlabelled_road_users": unlabelled_road_users,
    "prediction_entities": predictions,
    "prediction_entities_without": prediction_entities_without,
    "loops": loops,
    "loop_points": sorted(loop_points),
    "modes_messages": modes_messages,
    "bad_probabilities": bad_probabilities,
    "unsorted_modes": unsorted_modes,
    "last_running_rmse": last_rmse,
    "image_is_png": image_is_png,
    "grid": grid,
    "lanelet2_entities": lanelet2_entities,
    "chunk_compression": sorted({c.compression for c in summary.chunk_indexes}),
}))
