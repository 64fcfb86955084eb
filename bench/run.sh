#!/usr/bin/env bash
# Runs satdata's benchmarks and, on the same data in the same run, the Python tools a user would otherwise use.
#   bench/run.sh fps      exact FPS 10,000 -> 1,024 points: satdata vs fpsample
#   bench/run.sh layout   shard read rates for three point-cloud layouts: satdata's reader vs pyarrow, polars
#   bench/run.sh human    MANO/keypoints -> joints, 640x480 depth -> FPS 1,024 points: satdata vs NumPy + fpsample
#   bench/run.sh          all
set -euo pipefail
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ] || ! .venv/bin/python -c "import fpsample, pyarrow, polars, PIL" 2>/dev/null; then
  python3 -m venv .venv
  .venv/bin/python -m pip install -q -r bench/requirements.txt
fi
what="${1:-all}"
if [ "$what" = fps ] || [ "$what" = all ]; then
  cargo bench --bench fps -- --noplot 2>&1 | grep -E "^fps|time:"
  .venv/bin/python bench/fps_compare.py
fi
if [ "$what" = layout ] || [ "$what" = all ]; then
  cargo bench --bench shard_layout -- --noplot 2>&1 | grep -E "rows|^shard_read|thrpt:"
  .venv/bin/python bench/layout_read.py
fi
if [ "$what" = human ] || [ "$what" = all ]; then
  cargo bench --bench human -- --noplot 2>&1 | grep -E "^human|time:|thrpt:"
  .venv/bin/python bench/human_compare.py
fi
