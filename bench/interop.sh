#!/usr/bin/env bash
# Interop speed: `export lerobot`, `ingest lerobot` of that export, `export mcap`, and `ingest lerobot` of the
# real LeRobot v3.0 sample (when ../shared is present), on a generated dataset, wall time per command.
#   bench/interop.sh [EPISODES]   (default 20 episodes of 20 s: 12,000 samples of a 12-joint xHand, N = 1024)
set -euo pipefail
cd "$(dirname "$0")/.."
episodes="${1:-20}"
# SATDATA_BIN=path runs another build of satdata instead (e.g. to check the script with a debug build).
bin="${SATDATA_BIN:-${CARGO_TARGET_DIR:-target}/fast/satdata}"
[ -n "${SATDATA_BIN:-}" ] || cargo build --profile fast --quiet
dir="${CARGO_TARGET_DIR:-target}/bench-data/interop"
mkdir -p "$dir"
"$bin" --quiet ingest synthetic -e xhand_right --episodes "$episodes" --seconds 20 --cloud-rate 15 \
  --cloud-points 2048 -N 1024 --out "$dir/src" --overwrite
rows=$(python3 -c "import json,sys; print(json.load(open(sys.argv[1]))['totals']['samples'])" "$dir/src/manifest.json")
timed() {
  local what="$1"; shift
  local t0 t1
  t0=$(date +%s.%N); "$@" > /dev/null; t1=$(date +%s.%N)
  python3 -c "import sys; s=float(sys.argv[2])-float(sys.argv[1]); r=int(sys.argv[3]); print(f'{sys.argv[4]:<34} {s:7.2f} s  {r/s:9.0f} frames/s')" "$t0" "$t1" "$rows" "$what"
}
echo "dataset: $rows samples ($(du -sh "$dir/src" | cut -f1)), xhand_right, N = 1024 with colours"
timed "export lerobot (with clouds)" "$bin" --quiet export lerobot "$dir/src" --out "$dir/lerobot" --overwrite
timed "export lerobot --no-pointclouds" "$bin" --quiet export lerobot "$dir/src" --out "$dir/lerobot-nc" --overwrite --no-pointclouds
timed "ingest lerobot (export, clouds)" "$bin" --quiet ingest lerobot "$dir/lerobot" -m "$dir/lerobot/meta/satdata_mapping.toml" -N 1024 --out "$dir/back" --overwrite
timed "export mcap (all episodes)" "$bin" --quiet export mcap "$dir/src" --out "$dir/all.mcap" --overwrite
du -sh "$dir/lerobot" "$dir/lerobot-nc" "$dir/all.mcap"
if [ -d ../shared/conformance/lerobot_v3_record-test ]; then
  t0=$(date +%s.%N)
  "$bin" --quiet ingest lerobot ../shared/conformance/lerobot_v3_record-test -m mappings/lerobot/so101_follower.toml \
    --out "$dir/so101" --overwrite
  t1=$(date +%s.%N)
  python3 -c "import sys; print(f'ingest lerobot (real v3.0 sample, 1,492 frames) {float(sys.argv[2])-float(sys.argv[1]):.2f} s')" "$t0" "$t1"
fi
