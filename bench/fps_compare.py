"""Times the `fpsample` package on the clouds of `cargo bench --bench fps` (target/bench-data/fps_clouds.npy),
10,000 -> 1,024 points, and checks whether its result is the exact FPS order satdata computes."""

import sys
import time
from pathlib import Path

import fpsample
import numpy as np

root = Path(__file__).resolve().parent.parent
clouds = np.load(root / "target/bench-data/fps_clouds.npy")
names = ["cube", "scene"]


def best_ms(f, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        out = f()
        times.append(time.perf_counter() - t)
    return min(times) * 1e3, out


def exact_fps(p, k):
    """Textbook FPS in NumPy (float32, lowest index on ties), for checking orders."""
    d = np.full(len(p), np.inf, dtype=np.float32)
    out = [0]
    for _ in range(k - 1):
        q = p[out[-1]]
        d = np.minimum(d, ((p - q) ** 2).sum(axis=1, dtype=np.float32))
        out.append(int(np.argmax(d)))
    return np.array(out)


print(f"fpsample {fpsample.__version__ if hasattr(fpsample, '__version__') else ''}, numpy {np.__version__}")
print("cloud  method                        ms/cloud  exact FPS order")
for name, cloud in zip(names, clouds):
    cloud = np.ascontiguousarray(cloud, dtype=np.float32)
    ref = exact_fps(cloud, 1024)
    for label, f in [
        ("fps_sampling", lambda: fpsample.fps_sampling(cloud, 1024, start_idx=0)),
        ("bucket_fps_kdline_sampling h=5", lambda: fpsample.bucket_fps_kdline_sampling(cloud, 1024, h=5, start_idx=0)),
        ("bucket_fps_kdline_sampling h=7", lambda: fpsample.bucket_fps_kdline_sampling(cloud, 1024, h=7, start_idx=0)),
    ]:
        ms, idx = best_ms(f)
        same = np.array_equal(np.asarray(idx), ref)
        same_set = set(np.asarray(idx).tolist()) == set(ref.tolist())
        print(f"{name:6} {label:30} {ms:8.2f}  {'yes' if same else ('same set' if same_set else 'no')}")
sys.stdout.flush()
