"""The loader benchmark's Python side (bench/run.sh loader), on the dataset bench/run.sh builds.

Stages, each in its own process (so each peak RSS is its own). Every stage is timed in-process, after its
imports, and reports wall time and CPU time (user + system, all threads): on a machine shared with other
work only the CPU time is the stage's own.
  read_pyarrow   read-only: pyarrow reads every shard (all columns), no shuffle, no batches; one untimed
                 pass first (page cache, thread pool), then REPS timed passes, the fastest reported
  read_polars    read-only: polars reads every shard, the same way
  read_polars_loader_columns
                 read-only: polars reads only the 14 columns the loader reads when colours are not asked for
  pipeline       a pyarrow + NumPy pipeline doing the loader's job: row groups in a shuffled order, windows
                 of 16 row groups (4,096 rows) shuffled in memory, batches of 256 padded to D_max,
                 q01/q99-normalized, points cut to M, as NumPy arrays
  satdata        satdata.Loader (the Rust loader through the Python binding) into NumPy, same job, 4 epochs a
                 pass, the fastest of REPS passes after an untimed one
  check          satdata.Loader's first batches against the same rows read and processed by pyarrow + NumPy

With several stages, a summary follows: each loader's rate over the fastest read-only rate (the goals), with
the Rust loader's runs read from the file named by RUST_LOADER_RUNS (`satdata-trainer loader-bench --json`
lines; bench/run.sh loader writes it).

Usage: python bench/loader_compare.py DATASET [stage ...]   (all stages by default)
"""

import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

BATCH, WINDOW_GROUPS = 256, 16


EPOCHS = 4
# Timed passes per stage (the best is reported); the pyarrow + NumPy pipeline, 20 times slower, runs once.
REPS = 5


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def cpu_s() -> float:
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def shards(ds: Path):
    m = json.loads((ds / "manifest.json").read_text())
    return m, [ds / s["file"] for s in m["shards"]]


def normalization(ds: Path):
    doc = json.loads((ds / "stats" / "normalization.json").read_text())
    lut = {}
    for e in doc["embodiments"]:
        for j in e["joints"]:
            lut[(e["id"], j["index"])] = (j["action"]["q01"], j["action"]["q99"], j["position"]["q01"], j["position"]["q99"])
    return lut


def best_pass(read, passes=None):
    """One untimed pass of `read()` (page cache, thread pool), then `passes` timed ones (REPS by default): the
    fastest, as (rows, seconds, CPU seconds). Every stage reports its best pass, so that noise on a shared
    machine does not favour one side."""
    read()
    best = None
    for _ in range(passes or REPS):
        t0, c0 = time.perf_counter(), cpu_s()
        rows = read()
        run = (rows, time.perf_counter() - t0, cpu_s() - c0)
        if best is None or run[1] < best[1]:
            best = run
    return best


def read_pyarrow(ds):
    import pyarrow.parquet as pq

    m, files = shards(ds)
    return best_pass(lambda: sum(pq.read_table(f).num_rows for f in files))


def read_polars(ds):
    import polars as pl

    m, files = shards(ds)
    return best_pass(lambda: sum(pl.read_parquet(f).height for f in files))


# The columns satdata's loader decodes without colours (trainer/src/loader/block.rs).
LOADER_COLUMNS = ["sample_id", "domain", "embodiment_id", "num_joints", "actions", "action_mask", "state",
                  "joint_index", "joint_embodiment", "joint_function", "joint_rotation", "point_counts",
                  "points", "instruction"]


def read_polars_loader_columns(ds):
    import polars as pl

    m, files = shards(ds)
    return best_pass(lambda: sum(pl.read_parquet(f, columns=LOADER_COLUMNS).height for f in files))


def group_arrays(table, T, To, N, M):
    """One row group's columns as NumPy (tokens flattened), plus per-row token offsets."""
    acts = table["actions"].combine_chunks()
    offsets = acts.offsets.to_numpy()
    values = acts.values.flatten().to_numpy(zero_copy_only=False).reshape(-1, T)
    state = table["state"].combine_chunks().values.to_numpy(zero_copy_only=False)
    jidx = table["joint_index"].combine_chunks().values.to_numpy(zero_copy_only=False)
    emb_tok = table["joint_embodiment"].combine_chunks().values.to_numpy(zero_copy_only=False)
    fun = table["joint_function"].combine_chunks().values.to_numpy(zero_copy_only=False)
    rot = table["joint_rotation"].combine_chunks().values.to_numpy(zero_copy_only=False)
    mask = table["action_mask"].combine_chunks().values.to_numpy(zero_copy_only=False).reshape(-1, T)
    pts_col = table["points"].combine_chunks()
    pts = np.frombuffer(pts_col.buffers()[1], dtype="<f4").reshape(len(table), To, N, 3)[:, :, :M]
    counts = table["point_counts"].combine_chunks().values.to_numpy(zero_copy_only=False).reshape(-1, To)
    return dict(offsets=offsets, values=values, state=state, jidx=jidx, emb_tok=emb_tok, fun=fun, rot=rot,
                mask=mask, points=pts, counts=np.minimum(counts, M).astype(np.int32),
                emb=table["embodiment_id"].to_numpy(), sid=table["sample_id"].to_numpy())


def make_batch(rows, lut_arrays, T, M):
    """Padded, normalized batch of a list of (group arrays, row)."""
    B = len(rows)
    D = max(int(g["offsets"][r + 1] - g["offsets"][r]) for g, r in rows)
    actions = np.zeros((B, D, T), np.float32)
    state = np.zeros((B, D), np.float32)
    ids = np.zeros((B, D, 3), np.int64)
    tmask = np.zeros((B, D), bool)
    amask = np.zeros((B, T), bool)
    points = np.empty((B,) + rows[0][0]["points"].shape[1:], np.float32)
    counts = np.zeros((B, points.shape[1]), np.int32)
    sid = np.zeros(B, np.int64)
    a_lo, a_hi, s_lo, s_hi = lut_arrays
    for i, (g, r) in enumerate(rows):
        a, b = g["offsets"][r], g["offsets"][r + 1]
        d = b - a
        e = g["emb"][r]
        j = g["jidx"][a:b]
        lo, hi = a_lo[e, j], a_hi[e, j]
        actions[i, :d] = (2.0 * (g["values"][a:b] - lo[:, None]) / (hi - lo)[:, None] - 1.0)
        state[i, :d] = 2.0 * (g["state"][a:b] - s_lo[e, j]) / (s_hi[e, j] - s_lo[e, j]) - 1.0
        ids[i, :d, 0], ids[i, :d, 1], ids[i, :d, 2] = g["emb_tok"][a:b], g["fun"][a:b], g["rot"][a:b]
        tmask[i, :d] = True
        amask[i] = g["mask"][r]
        points[i] = g["points"][r]
        counts[i] = g["counts"][r]
        sid[i] = g["sid"][r]
    return dict(actions=actions, state=state, ids=ids, token_mask=tmask, action_mask=amask, points=points,
                point_counts=counts, sample_id=sid)


def lut_arrays(lut):
    E = max(e for e, _ in lut) + 1
    J = max(j for _, j in lut) + 1
    arrs = [np.ones((E, J)) for _ in range(4)]
    for (e, j), v in lut.items():
        for k in range(4):
            arrs[k][e, j] = v[k]
    return arrs


def pipeline(ds, M=1024, seed=0):
    import pyarrow.parquet as pq

    m, files = shards(ds)
    T, To, N = m["params"]["horizon"], m["params"]["obs_horizon"], m["params"]["points"]
    luts = lut_arrays(normalization(ds))
    rng = np.random.default_rng(seed)
    t0, c0 = time.perf_counter(), cpu_s()
    pfs = [pq.ParquetFile(f) for f in files]
    groups = [(k, g) for k, pf in enumerate(pfs) for g in range(pf.num_row_groups)]
    order = rng.permutation(len(groups))
    served = 0
    for w in range(0, len(order), WINDOW_GROUPS):
        window = [group_arrays(pfs[groups[i][0]].read_row_group(groups[i][1]), T, To, N, M) for i in order[w:w + WINDOW_GROUPS]]
        rows = [(g, r) for g in window for r in range(len(g["sid"]))]
        perm = rng.permutation(len(rows))
        for b in range(0, len(perm), BATCH):
            batch = make_batch([rows[i] for i in perm[b:b + BATCH]], luts, T, M)
            served += len(batch["sample_id"])
    return served, time.perf_counter() - t0, cpu_s() - c0


def satdata_loader(ds, M=1024):
    import satdata

    t0 = time.perf_counter()
    satdata.Loader(str(ds), batch_size=BATCH, points=M, normalize=True)
    open_s = time.perf_counter() - t0

    def run():
        # A fresh loader per pass (its opening is not timed: `open_s` reports it).
        loader = satdata.Loader(str(ds), batch_size=BATCH, points=M, normalize=True)
        served = 0
        for _ in range(EPOCHS):
            for b in loader:
                served += len(b["sample_id"])
        return served

    best = best_pass(run)
    return (*best, open_s)


def check(ds, M=1024, batches=4):
    import pyarrow.parquet as pq
    import satdata

    m, files = shards(ds)
    T, To, N = m["params"]["horizon"], m["params"]["obs_horizon"], m["params"]["points"]
    luts = lut_arrays(normalization(ds))
    got = []
    loader = satdata.Loader(str(ds), batch_size=BATCH, points=M, normalize=True)
    for b in loader:
        got.append(b)
        if len(got) == batches:
            break
    want_ids = set(int(s) for b in got for s in b["sample_id"])
    by_id = {}
    for f in files:
        pf = pq.ParquetFile(f)
        for g in range(pf.num_row_groups):
            ga = group_arrays(pf.read_row_group(g), T, To, N, M)
            for r, s in enumerate(ga["sid"].tolist()):
                if s in want_ids:
                    by_id[s] = (ga, r)
    worst = 0.0
    for b in got:
        ref = make_batch([by_id[int(s)] for s in b["sample_id"]], luts, T, M)
        for k in ("ids", "token_mask", "action_mask", "points", "point_counts", "sample_id"):
            assert np.array_equal(b[k], ref[k]), k
        for k in ("actions", "state"):
            worst = max(worst, float(np.max(np.abs(b[k] - ref[k]))))
            np.testing.assert_allclose(b[k], ref[k], rtol=1e-5, atol=1e-5)
    return len(got) * BATCH, worst


def summary(results, rust_file):
    """The loader's rates against the fastest read-only rate of the same run (the issue's ratios)."""
    read_only = {k: v for k, v in results.items() if k.startswith("read_")}
    if not read_only:
        return
    fastest = max(read_only, key=lambda k: read_only[k])
    limit = read_only[fastest]
    print(f"fastest read-only rate: {fastest} {limit:.0f} rows/s")
    if rust_file and Path(rust_file).is_file():
        runs = [json.loads(line) for line in Path(rust_file).read_text().splitlines() if line.strip()]
        best = max(r["rows_per_second"] for r in runs)
        print(f"Rust loader (best of {len(runs)} runs): {best:.0f} rows/s = {best / limit:.2f}x the fastest "
              f"read-only rate (goal 0.7x, floor 25,000 rows/s)")
    if "satdata" in results:
        py = results["satdata"]
        print(f"satdata.Loader into NumPy: {py:.0f} rows/s = {py / limit:.2f}x (goal 0.6x)")


def main():
    ds = Path(sys.argv[1])
    stages = sys.argv[2:] or ["read_pyarrow", "read_polars", "read_polars_loader_columns", "pipeline", "satdata",
                              "check"]
    if len(stages) > 1:
        results = {}
        for s in stages:
            out = subprocess.run([sys.executable, __file__, str(ds), s], check=True, capture_output=True, text=True)
            lines = out.stdout.strip().splitlines()
            for line in lines:
                if line.startswith("RESULT "):
                    results[s] = float(line.split()[1])
                else:
                    print(line)
        # RUST_LOADER_RUNS: a file of `satdata-trainer loader-bench --json` lines from the same run.
        summary(results, os.environ.get("RUST_LOADER_RUNS"))
        return
    s = stages[0]
    if s == "check":
        n, worst = check(ds)
        print(f"check: satdata.Loader's first {n} samples equal pyarrow + NumPy's batches of the same rows "
              f"(ids, masks, points, counts exact; actions/state max |diff| {worst:.2e})")
        return
    extra = ""
    if s == "satdata":
        n, secs, cpu, open_s = satdata_loader(ds)
        extra = f" ({EPOCHS} epochs, best of {REPS} passes; opening + SHA-256 verify {open_s:.2f} s)"
    else:
        n, secs, cpu = {"read_pyarrow": read_pyarrow, "read_polars": read_polars,
                        "read_polars_loader_columns": read_polars_loader_columns, "pipeline": pipeline}[s](ds)
        if s != "pipeline":
            extra = f" (best of {REPS} passes)"
    print(f"{s:26s} {n:7d} rows in {secs:6.2f} s: {n / secs:8.0f} rows/s, CPU {cpu * 1e6 / n:6.1f} us/row, "
          f"peak RSS {peak_mib():5.0f} MiB{extra}")
    print(f"RESULT {n / secs}")


if __name__ == "__main__":
    main()
