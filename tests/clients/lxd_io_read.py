"""Read a RounD-format dataset folder with lxd-io (a public levelX loader) and print what it
sees as JSON, for roundview's end-to-end tests to compare with its own reading.

usage: python lxd_io_read.py DATASET_DIR RECORDING_ID
"""
import json
import sys

from loguru import logger
from lxd_io import Dataset

logger.remove()
dataset = Dataset(sys.argv[1])
recording_id = int(sys.argv[2])
recording = dataset.get_recording(recording_id)
tracks = []
for track_id in recording.track_ids:
    track = recording.get_track(track_id)
    x = track.get_data("xCenter")
    heading = track.get_data("heading")
    lon_acc = track.get_data("lonAcceleration")
    tracks.append({
        "id": int(track_id),
        "class": track.get_meta_data("class"),
        "initial_frame": int(track.get_meta_data("initialFrame")),
        "num_frames": int(track.get_meta_data("numFrames")),
        "rows": int(len(x)),
        "first_x": float(x[0]),
        "last_heading": float(heading[-1]),
        "mid_lon_acceleration": float(lon_acc[len(lon_acc) // 2]),
    })
image = recording.get_background_image()
print(json.dumps({
    "dataset_id": dataset.id,
    "version": dataset.version,
    "recording_ids": [int(r) for r in dataset.recording_ids],
    "location_ids": [int(l) for l in dataset.location_ids],
    "frame_rate": float(recording.get_meta_data("frameRate")),
    "num_tracks": int(recording.get_meta_data("numTracks")),
    "num_frames": len(recording.frames),
    "background_shape": list(image.shape),
    "lanelet2_map_file": str(recording.lanelet2_map_file) if recording.lanelet2_map_file else None,
    "tracks": tracks,
}))
