"""Read a roundview Rerun recording with rerun-sdk's RrdReader: the last value of every
metrics series (by the frame timeline) and the entity paths, as JSON.

usage: python rrd_read.py FILE.rrd
"""
import json
import sys

from rerun.experimental import RrdReader

last = {}
entities = {}
for chunk in RrdReader(sys.argv[1]).stream():
    path = chunk.entity_path
    entities[path] = entities.get(path, 0) + chunk.num_rows
    if not path.startswith("/metrics/"):
        continue
    batch = chunk.to_record_batch()
    names = batch.schema.names
    if "frame" not in names or "Scalars:scalars" not in names:
        continue
    frames = batch.column(names.index("frame")).to_pylist()
    values = batch.column(names.index("Scalars:scalars")).to_pylist()
    for frame, value in zip(frames, values):
        if value and (path not in last or frame >= last[path][0]):
            last[path] = (frame, value[0])
print(json.dumps({"last": {k: v[1] for k, v in last.items()}, "entities": entities}))
