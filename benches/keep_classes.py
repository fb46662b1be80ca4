"""Copy one RounD-format recording keeping only some classes (track ids renumbered, counts
updated), for tools that cannot read the others (omega-prime fails on pedestrian, bus,
trailer and motorcycle tracks).

usage: python keep_classes.py SRC_DATA_DIR DST_DATA_DIR RECORDING_ID class[,class...]
"""
import shutil
import sys
from pathlib import Path

import polars as pl

src, dst, rid, keep = Path(sys.argv[1]), Path(sys.argv[2]), int(sys.argv[3]), sys.argv[4].split(",")
dst.mkdir(parents=True, exist_ok=True)
p = f"{rid:02d}_"
meta = pl.read_csv(src / f"{p}tracksMeta.csv")
kept = meta.filter(pl.col("class").is_in(keep)).sort("trackId")
mapping = pl.DataFrame({"trackId": kept["trackId"], "newId": list(range(kept.height))})
tracks = pl.read_csv(src / f"{p}tracks.csv").join(mapping, on="trackId").with_columns(pl.col("newId").alias("trackId")).drop("newId").sort(["trackId", "frame"])
kept = kept.join(mapping, on="trackId").with_columns(pl.col("newId").alias("trackId")).drop("newId")
rec = pl.read_csv(src / f"{p}recordingMeta.csv")
vrus = kept.filter(pl.col("class").is_in(["pedestrian", "bicycle", "motorcycle"])).height
rec = rec.with_columns(numTracks=pl.lit(kept.height), numVRUs=pl.lit(vrus), numVehicles=pl.lit(kept.height - vrus))
float_cols = [c for c, t in tracks.schema.items() if t == pl.Float64]
tracks.write_csv(dst / f"{p}tracks.csv", float_precision=4)
kept.write_csv(dst / f"{p}tracksMeta.csv", float_precision=4)
rec.write_csv(dst / f"{p}recordingMeta.csv")
shutil.copy(src / f"{p}background.png", dst / f"{p}background.png")
print(f"kept {kept.height} tracks, {tracks.height} rows")
