#!/usr/bin/env bash
# Runs every check of the project: formatting, clippy, and all tests of the workspace.
# It first installs what the tests need, when missing:
#   - fontconfig and a TrueType font (Debian packages fontconfig, fonts-dejavu-core) for chart tests;
#   - the HDF5 C library (Debian package libhdf5-dev) for the `hdf5` feature (`ingest sim` on Minari / D4RL);
#   - a Python virtual environment in .venv with tests/requirements.txt (pyarrow, polars, numpy; rosbags for
#     the robot-log tests; zarr, numcodecs, h5py for the simulation stores) for the tests that read shards,
#     recordings and sample stores with other tools.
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
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import pyarrow, polars, numpy, rosbags, zarr, numcodecs, h5py, scipy" 2>/dev/null; then
  echo "== creating .venv with tests/requirements.txt"
  "$PY" -m venv .venv
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r tests/requirements.txt
fi
export SATDATA_PYTHON="$PWD/.venv/bin/python"

echo "== cargo fmt --check"
cargo fmt --all -- --check
echo "== cargo clippy --workspace --all-targets --all-features -- -D warnings"
cargo clippy --workspace --all-targets --all-features --quiet -- -D warnings
echo "== cargo test --workspace --all-features"
cargo test --workspace --all-features
