"""Writes DATASET/stats/normalization.json (schemas/normalization-v1.md) with NumPy, for the loader benchmark
(the same statistics `satdata stats` writes, computed independently: linear quantiles over valid steps)."""

import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq


def block(v):
    v = np.asarray(v, dtype=np.float64)
    return {"count": int(v.size), "min": float(v.min()), "max": float(v.max()), "mean": float(v.mean()),
            "std": float(v.std(ddof=1)), "q01": float(np.quantile(v, 0.01)), "q50": float(np.quantile(v, 0.5)),
            "q99": float(np.quantile(v, 0.99))}


def main():
    ds = Path(sys.argv[1])
    m = json.loads((ds / "manifest.json").read_text())
    T = m["params"]["horizon"]
    pos, act = {}, {}
    for s in m["shards"]:
        t = pq.read_table(ds / s["file"], columns=["embodiment_id", "joint_index", "state", "actions", "action_mask"])
        emb = t["embodiment_id"].to_numpy()
        for i in range(len(t)):
            j = np.asarray(t["joint_index"][i].values)
            st = np.asarray(t["state"][i].values)
            a = np.asarray(t["actions"][i].values.flatten()).reshape(-1, T)
            mask = np.asarray(t["action_mask"][i].values, dtype=bool)
            for k, jj in enumerate(j.tolist()):
                pos.setdefault((int(emb[i]), jj), []).append(st[k])
                act.setdefault((int(emb[i]), jj), []).append(a[k][mask])
    embs = {}
    for (e, j) in sorted(pos):
        embs.setdefault(e, []).append({"index": j, "name": f"joint{j}", "lower": 0.0, "upper": 0.0,
                                       "position": block(pos[(e, j)]), "action": block(np.concatenate(act[(e, j)]))})
    doc = {"format": "satdata-normalization", "version": 1,
           "quantiles": "exact: linear interpolation between order statistics (numpy's default)",
           "datasets": [str(ds)], "embodiments": [{"id": e, "name": str(e), "joints": j} for e, j in embs.items()]}
    (ds / "stats").mkdir(exist_ok=True)
    (ds / "stats" / "normalization.json").write_text(json.dumps(doc, indent=1))


if __name__ == "__main__":
    main()
