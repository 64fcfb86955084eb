"""`ingest sim` comparison: the same zarr -> shards conversion in Python (zarr + numpy + pyarrow).

    python bench/sim_compare.py make      writes target/bench-data/sim_bench.zarr (DP3 Adroit door layout,
                                          20 episodes x 200 frames, 512-point clouds, Blosc zstd chunks of 100)
    python bench/sim_compare.py convert [DATASET]
                                          times the conversion on it and prints frames/s; with DATASET (what
                                          `satdata ingest sim` wrote from the same store with the same shapes)
                                          it then checks that both sides produced the same samples

The conversion does what `satdata ingest sim --preset adroit_door --fps 50 -T 16 --obs-horizon 2 -N 256`
does on that store: read data/action, data/state, data/point_cloud and meta/episode_ends; map the
normalized commands onto the actuator ranges of presets/sim/adroit_door.toml and clamp them to the
codebook's joint limits; take hand positions from the state; cut one sample per frame (T = 16 steps, edge
padded, with a validity mask); order each needed cloud by farthest point sampling to 256 points with
fpsample's `fps_sampling` (start index 0, as the FPS benchmark uses it; each cloud once); write zstd Parquet with the action chunks as list<fixed_size_list<float32, 16>>, the mask, the
state and the two point-cloud frames as fixed-size binary. It writes no codebook tags, instructions or
manifest, so it does a little less work than satdata.
"""

import sys
import tempfile
import time
import tomllib
from pathlib import Path

import fpsample
import numcodecs
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import zarr

ROOT = Path(__file__).resolve().parent.parent
STORE = ROOT / "target/bench-data/sim_bench.zarr"
T, T_O, N = 16, 2, 256


def make():
    rng = np.random.default_rng(3)
    episodes, frames, points = 20, 200, 512
    n = episodes * frames
    t = np.arange(n)[:, None]
    action = (0.8 * np.sin(2 * np.pi * rng.uniform(0.005, 0.03, (1, 28)) * t
                           + rng.uniform(0, 6.28, (1, 28)))).astype(np.float32)
    state = (0.5 + 0.4 * np.sin(t / 20 + np.arange(24)[None, :])).astype(np.float32)
    base = rng.uniform([-0.3, -0.3, 0.0], [0.3, 0.3, 0.02], size=(points, 3)).astype(np.float32)
    obj = rng.normal(0, 0.03, size=(points // 4, 3)).astype(np.float32)
    cloud = np.broadcast_to(base, (n, points, 3)).copy()
    centre = np.stack([0.1 * np.cos(t[:, 0] / 30), 0.1 * np.sin(t[:, 0] / 30), 0.1 + 0 * t[:, 0]], 1)
    cloud[:, : points // 4] = obj[None] + centre[:, None, :].astype(np.float32)
    cloud += rng.normal(0, 0.001, size=cloud.shape).astype(np.float32)
    compressor = numcodecs.Blosc(cname="zstd", clevel=3, shuffle=1)
    root = zarr.group(zarr.DirectoryStore(str(STORE)), overwrite=True)
    data, meta = root.create_group("data"), root.create_group("meta")
    for name, arr in [("state", state), ("action", action), ("point_cloud", cloud)]:
        data.create_dataset(name, data=arr, chunks=(100,) + arr.shape[1:], compressor=compressor)
    meta.create_dataset("episode_ends", data=np.arange(1, episodes + 1, dtype=np.int64) * frames,
                        compressor=compressor)
    print(f"wrote {STORE}: {n} frames")


def fps(p, k):
    return np.asarray(fpsample.fps_sampling(np.ascontiguousarray(p, dtype=np.float32), k, start_idx=0))


def limits(names):
    emb = {}
    for f in ["adroit_arm_base.toml", "adroit_hand.toml"]:
        for j in tomllib.loads((ROOT / "codebook/embodiments" / f).read_text())["joints"]:
            emb[j["name"]] = (j["lower"], j["upper"])
    return np.array([emb[n][0] for n in names]), np.array([emb[n][1] for n in names])


def convert(out_dir):
    started = time.perf_counter()
    preset = tomllib.loads((ROOT / "presets/sim/adroit_door.toml").read_text())
    cols = preset["actions"]
    names = [c["joint"] for c in cols]
    lo = np.array([c["range"][0] for c in cols])
    hi = np.array([c["range"][1] for c in cols])
    jlo, jhi = limits(names)
    state_joints = preset["zarr"]["state_joints"]
    state_col = [state_joints.index(n) if n in state_joints else -1 for n in names]

    z = zarr.open(str(STORE), mode="r")
    action = z["data/action"][:].astype(np.float64)
    state = z["data/state"][:].astype(np.float64)
    cloud = z["data/point_cloud"][:]
    ends = z["meta/episode_ends"][:]
    targets = np.clip(lo + (np.clip(action, -1, 1) + 1) / 2 * (hi - lo), jlo, jhi)
    positions = targets.copy()
    for c, s in enumerate(state_col):
        if s >= 0:
            positions[:, c] = np.clip(state[:, s], jlo[c], jhi[c])

    ids, anchors, chunks, masks, states, points = [], [], [], [], [], []
    start = 0
    for e, end in enumerate(ends):
        n = end - start
        ordered = [cloud[start + k][fps(cloud[start + k], N)] for k in range(n)]
        for k in range(n):
            steps = np.arange(k, k + T)
            rows = start + np.minimum(steps, n - 1)
            ids.append(f"ep{e:04}")
            anchors.append(k)
            chunks.append(targets[rows].T.astype(np.float32))
            masks.append(steps < n)
            states.append(positions[start + k].astype(np.float32))
            obs = [max(k - i, 0) for i in range(T_O - 1, -1, -1)]
            points.append(b"".join(ordered[o].astype("<f4").tobytes() for o in obs))
        start = end
    d = len(names)
    flat = np.stack(chunks).reshape(-1)
    inner = pa.FixedSizeListArray.from_arrays(pa.array(flat, pa.float32()), T)
    actions = pa.ListArray.from_arrays(pa.array(np.arange(0, len(chunks) * d + 1, d, dtype=np.int32)), inner)
    table = pa.table({
        "episode_id": pa.array(ids).dictionary_encode(),
        "start_frame": pa.array(anchors, pa.uint32()),
        "actions": actions,
        "action_mask": pa.FixedSizeListArray.from_arrays(pa.array(np.concatenate(masks)), T),
        "state": pa.array([s for s in states], pa.list_(pa.float32())),
        "points": pa.array(points, pa.binary(T_O * N * 12)),
    })
    pq.write_table(table, Path(out_dir) / "shard-00000.parquet", compression="zstd", compression_level=3,
                   row_group_size=256)
    seconds = time.perf_counter() - started
    frames = int(ends[-1])
    return frames, len(chunks), seconds, table


def compare(table, dataset):
    """Checks that satdata's dataset holds the same samples: actions, mask and state to float32 rounding,
    and the same points in each cloud frame (the same FPS order where the two FPS codes agree)."""
    files = sorted(Path(dataset, "shards").glob("*.parquet"))
    theirs = pa.concat_tables([pq.read_table(f, columns=["episode_id", "start_frame", "actions",
                                                          "action_mask", "state", "points"]) for f in files])
    key = lambda ep, k: (str(ep).split("/")[-1], int(k))
    index = {key(e, k): i for i, (e, k) in enumerate(zip(theirs["episode_id"].to_pylist(),
                                                        theirs["start_frame"].to_pylist()))}
    mine = {key(e, k): i for i, (e, k) in enumerate(zip(table["episode_id"].to_pylist(),
                                                       table["start_frame"].to_pylist()))}
    if set(index) != set(mine):
        print(f"DIFFERENT: {len(mine)} python samples, {len(index)} satdata samples "
              f"({len(set(mine) ^ set(index))} keys on one side only)")
        return False
    order = [index[k] for k in mine]
    theirs = theirs.take(pa.array(order))
    flat = lambda col: np.asarray(col.combine_chunks().flatten().flatten(), dtype=np.float64)
    a_diff = np.abs(flat(table["actions"]) - flat(theirs["actions"])).max()
    s_diff = np.abs(np.concatenate(table["state"].to_numpy(zero_copy_only=False)).astype(np.float64)
                    - np.concatenate(theirs["state"].to_numpy(zero_copy_only=False))).max()
    m_same = np.array_equal(np.asarray(table["action_mask"].combine_chunks().flatten()),
                            np.asarray(theirs["action_mask"].combine_chunks().flatten()))
    pts = lambda t: np.frombuffer(t["points"].combine_chunks().buffers()[1], dtype="<f4").reshape(
        len(t) * T_O, N, 3)
    p1, p2 = pts(table), pts(theirs)
    same_order = np.all(p1 == p2, axis=(1, 2))
    same_set = np.array([same_order[i] or np.array_equal(np.unique(p1[i], axis=0), np.unique(p2[i], axis=0))
                         for i in range(len(p1))])
    ok = a_diff < 1e-6 and s_diff < 1e-6 and m_same and same_set.all()
    print(f"{'SAME' if ok else 'DIFFERENT'} output: {len(order)} samples; actions max |diff| {a_diff:.1e}, "
          f"state {s_diff:.1e}, masks {'equal' if m_same else 'differ'}; cloud frames with the same points "
          f"{same_set.mean():.1%}, in the same FPS order {same_order.mean():.1%}")
    return ok


def main():
    what = sys.argv[1] if len(sys.argv) > 1 else "convert"
    if what == "make":
        make()
        return
    with tempfile.TemporaryDirectory() as out:
        frames, samples, seconds, table = convert(out)
    print(f"python zarr + numpy + fpsample + pyarrow: {frames} frames, {samples} samples in {seconds:.2f} s: "
          f"{frames / seconds:,.0f} frames/s")
    if len(sys.argv) > 2:
        if not compare(table, sys.argv[2]):
            sys.exit(1)
    else:
        print("output not compared: pass the dataset `satdata ingest sim` wrote from this store (bench/run.sh sim)")


if __name__ == "__main__":
    main()
