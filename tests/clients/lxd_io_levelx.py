"""Read a levelX dataset folder (highD, inD, exiD, uniD, rounD) with lxd-io and print what
it sees of its first recording as JSON, for roundview's end-to-end tests.

usage: python lxd_io_levelx.py DATASET_DIR
"""
import json
import sys

from loguru import logger
from lxd_io import Dataset

logger.remove()
dataset = Dataset(sys.argv[1])
recording = dataset.get_recording(dataset.recording_ids[0])
rows = 0
classes = []
for track_id in recording.track_ids:
    track = recording.get_track(track_id)
    rows += len(track.get_data("frame"))
    classes.append(track.get_meta_data("class"))
image = recording.get_background_image()
print(json.dumps({
    "dataset_id": dataset.id,
    "version": dataset.version,
    "recording_ids": [int(r) for r in dataset.recording_ids],
    "location_ids": [int(l) for l in dataset.location_ids],
    "tracks": len(recording.track_ids),
    "rows": rows,
    "classes": classes,
    "frames": len(recording.frames),
    "background_shape": list(image.shape),
}))
