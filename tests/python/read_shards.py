"""Reads a satdata dataset with pyarrow and polars exactly as schemas/shard-v1.md documents, and prints
what it found as JSON (the Rust test compares it with satdata's own reader)."""

import json
import sys
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow.parquet as pq

dataset = Path(sys.argv[1])
rows = [int(r) for r in sys.argv[2].split(",")]
manifest = json.loads((dataset / "manifest.json").read_text())
T = manifest["params"]["horizon"]
T_o = manifest["params"]["obs_horizon"]
N = manifest["params"]["points"]
files = [dataset / s["file"] for s in manifest["shards"]]

# pyarrow: one table over all shards.
table = pq.ParquetDataset(files).read()
points = np.frombuffer(table["points"].combine_chunks().buffers()[1], dtype="<f4").reshape(len(table), T_o, N, 3)
out = {"pyarrow": {"rows": len(table), "samples": []}, "polars": {"rows": 0, "samples": []}}
for r in rows:
    actions = np.asarray(table["actions"][r].values.flatten(), dtype=np.float32).reshape(-1, T)
    out["pyarrow"]["samples"].append({
        "sample_id": table["sample_id"][r].as_py(),
        "embodiment": table["embodiment"][r].as_py(),
        "instruction": table["instruction"][r].as_py(),
        "actions_shape": list(actions.shape),
        "actions": actions.ravel().tolist(),
        "function": table["joint_function"][r].as_py(),
        "points_frame1": points[r, 1, :4].ravel().tolist(),
        "point_counts": table["point_counts"][r].as_py(),
    })

# polars: lazy scan of the same shards.
df = pl.scan_parquet([str(f) for f in files]).collect()
pts = (
    df["points"]
    .bin.reinterpret(dtype=pl.Array(pl.Float32, T_o * N * 3), endianness="little")
    .reshape((-1, T_o, N, 3))
    .to_numpy()
)
out["polars"]["rows"] = df.height
for r in rows:
    actions = np.stack(df["actions"][r].to_numpy())
    out["polars"]["samples"].append({
        "sample_id": int(df["sample_id"][r]),
        "embodiment": df["embodiment"][r],
        "instruction": df["instruction"][r],
        "actions_shape": list(actions.shape),
        "actions": actions.astype(np.float32).ravel().tolist(),
        "function": df["joint_function"][r].to_list(),
        "points_frame1": pts[r, 1, :4].ravel().tolist() if df["points"][r] is not None else None,
        "point_counts": None if df["point_counts"][r] is None else df["point_counts"][r].to_list(),
    })
print(json.dumps(out))
