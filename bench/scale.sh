#!/usr/bin/env bash
# Scale-out speed on this machine (README "Scale-out", docs/scale.md):
#   1. one `satdata ingest` process (rayon on every core) against the Ray driver with 2 workers (one core
#      each, RAYON_NUM_THREADS=1) on the same synthetic input: frames/s, and the merge's share;
#   2. `satdata merge` time as a function of the number of parts (the parts made beforehand, not timed).
# Both results are checked byte-identical to the single-process dataset.
#
# Usage: bench/scale.sh   (PROFILE=fast by default, or SATDATA_BIN=BINARY; EPISODES, SECONDS_PER_EPISODE, POINTS
#        resize the input)
set -euo pipefail
cd "$(dirname "$0")/.."

PROFILE="${PROFILE:-fast}"
EPISODES="${EPISODES:-8}"
SECONDS_PER_EPISODE="${SECONDS_PER_EPISODE:-10}"
POINTS="${POINTS:-1024}"
PY="${SATDATA_PYTHON:-.venv/bin/python}"

TARGET_DIR="$(cargo metadata --format-version 1 --no-deps | "$PY" -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
if [ -n "${SATDATA_BIN:-}" ]; then
  BIN="$SATDATA_BIN"                       # a binary built already
else
  cargo build --quiet --profile "$PROFILE"
  BIN="$TARGET_DIR/$PROFILE/satdata"
fi
OUT="$TARGET_DIR/bench-data/scale"
rm -rf "$OUT"
mkdir -p "$OUT"

ARGS=(synthetic -e xhand_right,allegro_right,shadow_right,inspire_right --episodes "$EPISODES"
      --seconds "$SECONDS_PER_EPISODE" -N "$POINTS")

now() { "$PY" -c 'import time; print(time.perf_counter())'; }
field() { "$PY" -c "import json, sys; v = json.load(open('$1'))$2; print(f'{v:.2f}' if isinstance(v, float) else v)"; }
same() {  # same DIR_A DIR_B: every file byte-identical
  (cd "$1" && find . -type f | sort | xargs sha256sum) > "$OUT/a.sums"
  (cd "$2" && find . -type f | sort | xargs sha256sum) > "$OUT/b.sums"
  cmp -s "$OUT/a.sums" "$OUT/b.sums" && echo identical || echo DIFFERENT
}

echo "== one process (rayon, $(nproc) threads)"
t0=$(now)
"$BIN" --json ingest "${ARGS[@]}" --out "$OUT/whole" > "$OUT/whole.json"
t1=$(now)
FRAMES=$(field "$OUT/whole.json" "['frames']")
SAMPLES=$(field "$OUT/whole.json" "['samples']")
ONE=$("$PY" -c "print(f'{$t1 - $t0:.2f}')")

echo "== Ray, 2 workers x 1 thread, 2 parts"
t0=$(now)
PYTHONPATH=python "$PY" -m satdata.ray ingest "${ARGS[@]}" --parts 2 --num-cpus 2 --cpus-per-task 1 \
  --out "$OUT/ray2" --satdata "$BIN" --json > "$OUT/ray2.json"
t1=$(now)
RAY_WALL=$("$PY" -c "print(f'{$t1 - $t0:.2f}')")
RAY_PARTS=$(field "$OUT/ray2.json" "['parts_seconds']")
RAY_MERGE=$(field "$OUT/ray2.json" "['merge_seconds']")
RAY_SAME=$(same "$OUT/whole" "$OUT/ray2")

echo "== Ray, 2 workers x 1 thread, 8 parts"
t0=$(now)
PYTHONPATH=python "$PY" -m satdata.ray ingest "${ARGS[@]}" --parts 8 --num-cpus 2 --cpus-per-task 1 \
  --out "$OUT/ray8" --satdata "$BIN" --json > "$OUT/ray8.json"
t1=$(now)
RAY8_WALL=$("$PY" -c "print(f'{$t1 - $t0:.2f}')")
RAY8_PARTS=$(field "$OUT/ray8.json" "['parts_seconds']")
RAY8_MERGE=$(field "$OUT/ray8.json" "['merge_seconds']")
RAY8_SAME=$(same "$OUT/whole" "$OUT/ray8")

echo "== one part alone, 1 thread (per-part throughput)"
t0=$(now)
RAYON_NUM_THREADS=1 "$BIN" --json ingest "${ARGS[@]}" --part 0/2 --out "$OUT/part-alone" > "$OUT/part.json"
t1=$(now)
PART_FRAMES=$(field "$OUT/part.json" "['frames']")
PART_S=$("$PY" -c "print(f'{$t1 - $t0:.2f}')")

echo "== merge time by number of parts"
MERGE_ROWS=""
for N in 1 2 4 8 16; do
  parts=()
  for ((i = 0; i < N; i++)); do
    "$BIN" --quiet ingest "${ARGS[@]}" --part "$i/$N" --out "$OUT/m$N/part-$i"
    parts+=("$OUT/m$N/part-$i")
  done
  t0=$(now)
  "$BIN" --quiet merge "${parts[@]}" --out "$OUT/m$N/merged"
  t1=$(now)
  S=$("$PY" -c "print(f'{$t1 - $t0:.2f}')")
  MERGE_ROWS+="| $N | $S | $("$PY" -c "print(f'{$SAMPLES / ($t1 - $t0):,.0f}')") | $(same "$OUT/whole" "$OUT/m$N/merged") |"$'\n'
  rm -rf "$OUT/m$N"
done

BYTES=$(du -sb "$OUT/whole/shards" | cut -f1)
rate() { "$PY" -c "print(f'{$1 / $2:,.0f}')"; }
cat <<EOF

Input: ${ARGS[*]} (T=16, T_o=2): $FRAMES frames, $SAMPLES samples, $((BYTES / 1048576)) MiB of shards; $(nproc) cores.

| run | wall s | frames/s | of which merge s | same bytes as one process |
|---|---|---|---|---|
| one process, rayon on $(nproc) threads | $ONE | $(rate "$FRAMES" "$ONE") | - | - |
| Ray, 2 workers x 1 thread, 2 parts (whole command) | $RAY_WALL | $(rate "$FRAMES" "$RAY_WALL") | $RAY_MERGE | $RAY_SAME |
| Ray, 2 parts: tasks only (submit to last part done) | $RAY_PARTS | $(rate "$FRAMES" "$RAY_PARTS") | | |
| Ray, 2 workers x 1 thread, 8 parts (whole command) | $RAY8_WALL | $(rate "$FRAMES" "$RAY8_WALL") | $RAY8_MERGE | $RAY8_SAME |
| Ray, 8 parts: tasks only (submit to last part done) | $RAY8_PARTS | $(rate "$FRAMES" "$RAY8_PARTS") | | |
| one part (0/2) alone, 1 thread | $PART_S | $(rate "$PART_FRAMES" "$PART_S") | - | - |

| parts merged | merge s | samples/s | same bytes |
|---|---|---|---|
$MERGE_ROWS
EOF
