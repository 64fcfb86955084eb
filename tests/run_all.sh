#!/usr/bin/env bash
# Runs every check of the project: formatting, a default-features build and clippy, clippy with all
# features, and all tests of the workspace.
# It first installs what the tests need, when missing:
#   - fontconfig and a TrueType font (Debian packages fontconfig, fonts-dejavu-core) for chart tests;
#   - the HDF5 C library (Debian package libhdf5-dev) for the `hdf5` feature (`ingest sim` on Minari / D4RL);
#   - a Python virtual environment in .venv with tests/requirements.txt (pyarrow, polars, numpy; rosbags for
#     the robot-log tests; zarr, numcodecs, h5py for the simulation stores; pandas for the LeRobot tests;
#     maturin and pytest for the Python package; ray for the Ray driver's tests) for the tests that read
#     shards, recordings and sample stores with other tools.
# After the Rust tests it builds the Python package (python/) into .venv and runs its pytest tests (the loader,
# and the Ray driver on a local Ray cluster). Last it builds the trainer's CUDA workspace (trainer/cuda) with
# trainer/cuda/build.sh, which installs a CUDA toolkit from NVIDIA's wheels into trainer/cuda/.toolkit when
# nvcc is missing, and starts the binary against a stub driver (no GPU needed).
set -euo pipefail
cd "$(dirname "$0")/.."

if ! command -v fc-match >/dev/null 2>&1 || [ -z "$(fc-match -f '%{file}' sans-serif 2>/dev/null)" ]; then
  echo "== installing fontconfig and fonts-dejavu-core (chart tests)"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq fontconfig fonts-dejavu-core >/dev/null
fi

if ! pkg-config --exists hdf5 2>/dev/null && [ ! -f /usr/include/hdf5/serial/hdf5.h ]; then
  echo "== installing libhdf5-dev and pkg-config (the hdf5 feature)"
  SUDO=""; [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libhdf5-dev pkg-config >/dev/null
fi

PY="${PYTHON:-python3}"
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import pyarrow, polars, numpy, rosbags, zarr, numcodecs, h5py, pandas, ray, maturin, pytest, scipy" 2>/dev/null; then
  echo "== creating .venv with tests/requirements.txt"
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r tests/requirements.txt
fi
export SATDATA_PYTHON="$PWD/.venv/bin/python"
# A clean checkout gains nothing from incremental compilation, which would add gigabytes to target/.
export CARGO_INCREMENTAL="${CARGO_INCREMENTAL:-0}"

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo build --workspace (default features: the README's main job)"
cargo build --workspace --quiet
echo "== cargo clippy --workspace --all-targets -- -D warnings (default features)"
cargo clippy --workspace --all-targets --quiet -- -D warnings
echo "== cargo clippy --workspace --all-targets --all-features -- -D warnings"
cargo clippy --workspace --all-targets --all-features --quiet -- -D warnings
echo "== cargo test --workspace --all-features"
cargo test --workspace --all-features
echo "== Python package: build python/ into .venv, pytest python/tests (loader; Ray driver on a local Ray cluster)"
# The dev profile reuses what `cargo test` built (pyproject.toml's own profile, `fast`, is for users' installs).
# maturin's build backend runs the `maturin` executable, so the venv's bin goes first on PATH.
PATH="$PWD/.venv/bin:$PATH" MATURIN_PEP517_ARGS="--profile dev" \
  .venv/bin/python -m pip install -q --no-build-isolation --force-reinstall --no-deps ./python
# The satdata binary that `cargo test --all-features` just built (with the stats feature).
TARGET_DIR="$(cargo metadata --format-version 1 --no-deps | .venv/bin/python -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
# pytest exits 5 when it collects no test, which fails this script like any other failure.
SATDATA_BIN="$TARGET_DIR/debug/satdata" .venv/bin/python -m pytest -q -rs -p no:cacheprovider python/tests
echo "== the CUDA build: trainer/cuda/build.sh --smoke --profile dev (candle's kernels through nvcc; started against a stub driver)"
CARGO_TARGET_DIR="$TARGET_DIR" trainer/cuda/build.sh --smoke --profile dev
