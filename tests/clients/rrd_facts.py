"""What a viewer shows of a roundview Rerun recording, read with rerun-sdk's RrdReader: the
store's application and recording ids, whether the zones' labels are shown explicitly, and
on the frame timeline the frames that draw a prediction mean and those that clear the
predictions. Prints JSON.

usage: python rrd_facts.py FILE.rrd
"""
import json
import sys

from rerun.experimental import RrdReader

reader = RrdReader(sys.argv[1])
stores = [
    {"application_id": s.application_id, "recording_id": s.recording_id}
    for s in reader.recordings()
]
zone_labels_shown = None
mean_frames = []
clear_frames = []
for chunk in reader.stream():
    path = chunk.entity_path
    batch = chunk.to_record_batch()
    names = batch.schema.names
    frames = batch.column(names.index("frame")).to_pylist() if "frame" in names else []
    if path == "/world/zones" and "LineStrips2D:show_labels" in names:
        zone_labels_shown = batch.column(names.index("LineStrips2D:show_labels")).to_pylist()[0][0]
    elif path == "/world/prediction/mean" and "LineStrips2D:strips" in names:
        mean_frames += frames
    elif path == "/world/prediction" and "Clear:is_recursive" in names:
        clear_frames += frames
print(json.dumps({
    "stores": stores,
    "zone_labels_shown": zone_labels_shown,
    "mean_frames": sorted(mean_frames),
    "clear_frames": sorted(clear_frames),
}))
