"""What a viewer shows of a roundview Rerun recording, read with rerun-sdk's RrdReader: the
store's application and recording ids, whether the zones' labels are shown explicitly, and,
for road user TRACK, on the frame timeline the frames that draw its prediction by MODEL
(`/world/predictions/MODEL/TRACK`, MODEL `3d-a` unless given) and those that clear it (a
Clear on that entity), and the number of line strips the Lanelet2 map draws
(`/world/lanelet2`, null without one). For the road users (`/world/agents/<id>`), replayed
as a viewer resolves them (the latest value of each component at each frame): the rows
drawn, the rows that log their style (colours) themselves, and the rows drawn without a
colour and a label for each of their strips, or without the track id as the box's label.
Prints JSON.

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
# Per road user: (frame, strips, colors, labels) of each row, None where a row lacks it.
agent_rows = {}
for chunk in reader.stream():
    path = chunk.entity_path
    batch = chunk.to_record_batch()
    names = batch.schema.names
    frames = batch.column(names.index("frame")).to_pylist() if "frame" in names else []
    if path.startswith("/world/agents/") and path[len("/world/agents/"):].isdigit():
        column = lambda name: (
            batch.column(names.index(name)).to_pylist() if name in names else [None] * len(frames)
        )
        rows = zip(
            frames,
            column("LineStrips2D:strips"),
            column("LineStrips2D:colors"),
            column("LineStrips2D:labels"),
        )
        agent_rows.setdefault(path, []).extend(rows)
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
agents_drawn = agents_styled = agents_unstyled = 0
for path, rows in agent_rows.items():
    track_id = path[len("/world/agents/"):]
    colors = labels = None
    for frame, strips, row_colors, row_labels in sorted(rows, key=lambda r: r[0]):
        colors = row_colors if row_colors is not None else colors
        labels = row_labels if row_labels is not None else labels
        if row_colors is not None:
            agents_styled += 1
        if not strips:
            continue
        agents_drawn += 1
        if (
            colors is None
            or labels is None
            or len(colors) < len(strips)
            or len(labels) < len(strips)
            or labels[0] != track_id
        ):
            agents_unstyled += 1
print(json.dumps({
    "agents_drawn": agents_drawn,
    "agents_styled": agents_styled,
    "agents_unstyled": agents_unstyled,
    "stores": stores,
    "zone_labels_shown": zone_labels_shown,
    "lanelet2_strips": lanelet2_strips,
    "mean_frames": sorted(mean_frames),
    "clear_frames": sorted(clear_frames),
}))
