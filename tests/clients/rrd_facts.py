"""What a viewer shows of a roundview Rerun recording, read with rerun-sdk's RrdReader: the
store's application and recording ids, whether the zones' labels are shown explicitly, and,
for road user TRACK, on the frame timeline the frames that draw its prediction by MODEL
(`/world/predictions/MODEL/TRACK`, MODEL `3d-a` unless given) and those that clear it (a
Clear on that entity), and the number of line strips the Lanelet2 map draws
(`/world/lanelet2`, null without one). Prints JSON.

TRACK `all` takes every road user's prediction and clears.

usage: python rrd_facts.py FILE.rrd [TRACK [MODEL]]
"""
import json
import sys

from rerun.experimental import RrdReader

reader = RrdReader(sys.argv[1])
track = sys.argv[2] if len(sys.argv) > 2 else None
model = sys.argv[3] if len(sys.argv) > 3 else "3d-a"
predictions = f"/world/predictions/{model}/"
prediction = f"{predictions}{track}"
stores = [
    {"application_id": s.application_id, "recording_id": s.recording_id}
    for s in reader.recordings()
]
zone_labels_shown = None
lanelet2_strips = None
mean_frames = []
clear_frames = []
for chunk in reader.stream():
    path = chunk.entity_path
    batch = chunk.to_record_batch()
    names = batch.schema.names
    frames = batch.column(names.index("frame")).to_pylist() if "frame" in names else []
    if path == "/world/lanelet2" and "LineStrips2D:strips" in names:
        lanelet2_strips = len(batch.column(names.index("LineStrips2D:strips")).to_pylist()[0])
    elif path == "/world/zones" and "LineStrips2D:show_labels" in names:
        zone_labels_shown = batch.column(names.index("LineStrips2D:show_labels")).to_pylist()[0][0]
    elif track == "all" and path.startswith(predictions):
        if "LineStrips2D:strips" in names:
            mean_frames += frames
        if "Clear:is_recursive" in names:
            clear_frames += frames
    elif track is not None and path == prediction and "LineStrips2D:strips" in names:
        strips = batch.column(names.index("LineStrips2D:strips")).to_pylist()
        mean_frames += [f for f, s in zip(frames, strips) if s]
    elif track is not None and path == prediction and "Clear:is_recursive" in names:
        clear_frames += frames
print(json.dumps({
    "stores": stores,
    "zone_labels_shown": zone_labels_shown,
    "lanelet2_strips": lanelet2_strips,
    "mean_frames": sorted(mean_frames),
    "clear_frames": sorted(clear_frames),
}))
