#!/usr/bin/env bash
# Runs satdata's benchmarks and, on the same data in the same run, the Python tools a user would otherwise use.
#   bench/run.sh fps      exact FPS 10,000 -> 1,024 points: satdata vs fpsample
#   bench/run.sh layout   shard read/write rates for three point-cloud layouts: satdata vs pyarrow, polars
#   bench/run.sh robot    reading + decoding JointState and PointCloud2 from MCAP, ROS1 bag, ROS2 sqlite:
#                         satdata vs a plain rosbags script
#   bench/run.sh retarget vector retargeting to the xHand on four recordings (the sample, 2,000 synthetic frames,
#                         an untuned fast generator, real Aria MPS hands): satdata's ways of solving vs
#                         dex_retargeting, scored by FK on the public URDF (in its own venv .venv-bench,
#                         bench/requirements-retarget.txt; needs ../shared)
#   bench/run.sh sim      zarr -> shards (ingest sim), frames/s: satdata vs zarr + numpy + pyarrow
#   bench/run.sh human    MANO/keypoints -> joints, 640x480 depth -> FPS 1,024 points: satdata vs NumPy + fpsample
#   bench/run.sh stats    dataset statistics over >= 1 GB: satdata vs pyarrow + numpy and polars (bench/stats.sh)
#   bench/run.sh loader   the streaming loader, 30.8 KB rows into shuffled, padded, normalized batches of 256:
#                         satdata-trainer loader-bench and satdata.Loader (Python) vs a pyarrow + NumPy
#                         pipeline and the read-only pyarrow / polars rates, on one dataset in one run
#   bench/run.sh learn    sat-d16 trained on CPU on the committed sample mixture: held-out MSE vs the
#                         mean-chunk and hold-state baselines, training loss per embodiment (bench/learn.sh)
#   bench/run.sh scale-data SIZE_GB...
#                         ingest, validate (--quick and full) and stats at each size: time, rate, peak RSS
#                         (bench/big.sh; the data of each size is deleted before the next)
#   bench/run.sh          fps, layout, robot, sim and human
set -euo pipefail
cd "$(dirname "$0")/.."
what="${1:-all}"
if [ "$what" = retarget ]; then
  if [ ! -x .venv-bench/bin/python ] || ! .venv-bench/bin/python -c "import dex_retargeting, torch, six" 2>/dev/null; then
    python3 -m venv .venv-bench
    .venv-bench/bin/python -m pip install -q -r bench/requirements-retarget.txt
  fi
  cargo bench --bench retarget -- --noplot 2>&1 | grep -E "^retarget|thrpt:"
  env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE .venv-bench/bin/python bench/retarget_compare.py 2>&1 \
    | grep -v "Unable to resolve filename"
  exit 0
fi
if [ "$what" = learn ]; then
  exec bench/learn.sh
fi
if [ "$what" = scale-data ]; then
  shift
  exec bench/big.sh "$@"
fi
if [ "$what" = stats ]; then
  exec bench/stats.sh
fi
if [ "$what" = loader ]; then
  # The layout benchmark's rows (benches/shard_layout.rs: synthetic Shadow hand with mimic joints, 24 joints,
  # T = 64, stride 1, T_o = 2 x N = 1,024 points from 4,096-point clouds, row groups of 256), 4 times as many
  # episodes: 10,080 rows, about 125 MB of shards, larger than the loader's shuffle window.
  data="${CARGO_TARGET_DIR:-target}/bench-data/loader/dataset"
  cargo build --profile fast -p satdata -p satdata-trainer --bins
  bin="${CARGO_TARGET_DIR:-target}/fast"
  if [ ! -f "$data/manifest.json" ]; then
    "$bin/satdata" ingest synthetic -e shadow_right --episodes 24 --seconds 14 --rate 30 --cloud-rate 30 \
      --cloud-points 4096 --include-mimic -T 64 --max-pad 63 --stride 1 -N 1024 --row-group-rows 256 \
      --out "$data" --overwrite --quiet
  fi
  [ -f "$data/stats/normalization.json" ] || .venv/bin/python bench/loader_stats.py "$data"
  # This checkout's Python package, built as `pip install ./python` builds it (pyproject.toml: the fast
  # profile), installed beside the venv rather than into it: the figures are this checkout's whatever
  # satdata the venv holds. maturin's build backend runs the `maturin` executable, so the venv's bin goes
  # first on PATH.
  py="${CARGO_TARGET_DIR:-target}/bench-data/loader/python"
  rm -rf "$py"
  PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pip install -q --no-build-isolation --no-deps \
    --target "$py" ./python
  echo "== satdata-trainer loader-bench (Rust), batches of 256, normalized, 4 epochs"
  "$bin/satdata-trainer" loader-bench "$data" --normalize quantile --epochs 4 --quiet
  # Five more runs, each after an untimed epoch (--warmup), one JSON line each: the summary takes the best,
  # as every Python stage reports its best pass after an untimed one.
  runs="${CARGO_TARGET_DIR:-target}/bench-data/loader/rust-runs.jsonl"
  : > "$runs"
  for _ in 1 2 3 4 5; do
    "$bin/satdata-trainer" loader-bench "$data" --normalize quantile --epochs 4 --quiet --json --warmup \
      --no-shuffle-quality | .venv/bin/python -c 'import json, sys; print(json.dumps(json.load(sys.stdin)))' \
      >> "$runs"
  done
  echo "== Python (each stage its own process, timed in-process after its imports)"
  RUST_LOADER_RUNS="$runs" PYTHONPATH="$py" .venv/bin/python bench/loader_compare.py "$data"
  exit 0
fi
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import fpsample, pyarrow, polars, rosbags, zarr, PIL" 2>/dev/null; then
  python3 -m venv .venv
  .venv/bin/python -m pip install -q -r bench/requirements.txt
fi
if [ "$what" = fps ] || [ "$what" = all ]; then
  cargo bench --bench fps -- --noplot 2>&1 | grep -E "^fps|time:"
  .venv/bin/python bench/fps_compare.py
fi
if [ "$what" = layout ] || [ "$what" = all ]; then
  cargo bench --bench shard_layout -- --noplot 2>&1 | grep -E "rows|^shard_|thrpt:"
  .venv/bin/python bench/layout_read.py
fi
if [ "$what" = robot ] || [ "$what" = all ]; then
  cargo bench --bench robot_decode --features rosbags -- --noplot 2>&1 | grep -E "^robot|time:|thrpt:"
  .venv/bin/python bench/robot_compare.py
fi
if [ "$what" = sim ] || [ "$what" = all ]; then
  [ -f target/bench-data/sim_bench.zarr/.zgroup ] || .venv/bin/python bench/sim_compare.py make
  cargo bench --bench sim_ingest -- --noplot 2>&1 | grep -E "^sim_ingest|time:|thrpt:"
  # satdata's output on the same store and shapes, which sim_compare.py checks its own against.
  cargo run --profile fast -q -- --quiet ingest sim target/bench-data/sim_bench.zarr --preset adroit_door \
    --fps 50 -T 16 --obs-horizon 2 -N 256 --out target/bench-data/sim_bench_ds --overwrite
  .venv/bin/python bench/sim_compare.py convert target/bench-data/sim_bench_ds
fi
if [ "$what" = human ] || [ "$what" = all ]; then
  cargo bench --bench human -- --noplot 2>&1 | grep -E "^human|time:|thrpt:"
  .venv/bin/python bench/human_compare.py
fi
