#!/usr/bin/env bash
# Learning on the committed sample mixture (issue 12): ingests the samples as scripts/ingest_samples.sh does,
# with `satdata stats` over the whole mixture for the normalization, trains sat-d16 (the [model] of
# trainer/configs/sat-d16.toml, the [train] settings below) on CPU, evaluates on the held-out episodes and
# prints the figures:
#   - held-out sampled-action MSE against "predict the mean chunk" (target: < 0.5x) and "hold the state";
#   - the training loss of every embodiment of the mixture, early vs late in the run (target: falls).
# The held-out figures are printed twice: K = 1 Euler step (the flow's estimate of the mean chunk given the
# observation, the point prediction compared with the two point baselines) and K = 10 (a sample), from the
# weights' moving average (the default of eval), then from the raw weights.
# Usage: bench/learn.sh [OUT]   (default OUT = out/learn; PROFILE = cargo profile, default fast; STEPS,
# BATCH, LR, WARMUP, TAU (the flow-time distribution, default beta as in the shipped configs) and SEED
# (initialisation, noise, batch order and the held-out split; the README figures are seed 0) override the
# run's settings; MODEL = a config whose [model] is used instead of sat-d16's;
# VALIDATE_EVERY = steps between validations on the first 10 held-out batches (default 50; 0 = none);
# SKIP_INGEST=1 reuses OUT/samples; CANDLE_NUM_THREADS = the threads of candle's spinning barrier pool,
# which runs its element-wise kernels, default 1 here: on a machine shared with other jobs that barrier
# costs twice the CPU time for no gain at d16; the matmuls follow RAYON_NUM_THREADS).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-out/learn}"
profile="${PROFILE:-fast}"
steps="${STEPS:-400}"
batch="${BATCH:-16}"
lr="${LR:-1e-3}"
warmup="${WARMUP:-50}"
tau="${TAU:-beta}"
seed="${SEED:-0}"
export CANDLE_NUM_THREADS="${CANDLE_NUM_THREADS:-1}"
target="${CARGO_TARGET_DIR:-target}"
dir="$profile"; [ "$profile" = dev ] && dir=debug
samples="$out/samples"
if [ -z "${SKIP_INGEST:-}" ]; then
  cargo build --profile "$profile" -p satdata --features stats --bin satdata
  cargo build --profile "$profile" -p satdata-trainer --bin satdata-trainer
  bin="$target/$dir/satdata"
  "$bin" ingest npy samples/npy --out "$samples/npy" --points 512 --overwrite --quiet
  "$bin" ingest robot samples/robot/mcap/pick_place.mcap --mapping mappings/robot/sample_xarm7_xhand.toml \
    --out "$samples/robot" --points 512 --overwrite --quiet
  "$bin" ingest sim samples/sim/adroit_door_expert.zarr samples/sim/dexart_laptop_expert.zarr \
    samples/sim/bidexhands_handover.zarr --out "$samples/sim" --fps 50 --points 512 --overwrite --quiet
  "$bin" ingest human samples/human/hoi4d samples/human/arctic samples/human/mano_npz samples/human/aria \
    samples/human/egoexo4d samples/human/keypoints --arctic-without-mean --out "$samples/human" --points 512 \
    --overwrite --quiet
  "$bin" retarget samples/quest/bimanual_pick.xrhands samples/quest/bimanual_wave_streamer.log --robot xhand \
    --out "$samples/quest-joints" --dataset "$samples/quest" --points 512 --overwrite --quiet
  "$bin" stats "$samples"/npy "$samples"/robot "$samples"/sim "$samples"/human "$samples"/quest --by domain \
    --normalization "$samples/normalization.json" > /dev/null
fi
trainer="$target/$dir/satdata-trainer"
data=("$samples"/npy "$samples"/robot "$samples"/sim "$samples"/human "$samples"/quest)
cfg="$out/learn-d16.toml"
sed '/^\[train\]/,$d' "${MODEL:-trainer/configs/sat-d16.toml}" > "$cfg"
cat >> "$cfg" <<TOML
[train]
batch_size = $batch
steps = $steps
warmup = $warmup
lr = $lr
min_lr = 1e-6
finetune_lr = 1e-5
grad_clip = 1.0
seed = $seed
checkpoint_every = 200
log_every = 1
heldout = 0.15
sample_steps = 10
tau_distribution = "$tau"

[train.validation]
every = ${VALIDATE_EVERY:-50}
batches = 10
TOML
rm -rf "$out/run"
start=$(date +%s)
norm=()
[ -f "$samples/normalization.json" ] && norm=(--normalization "$samples/normalization.json")
"$trainer" train --quiet --data "${data[@]}" --config "$cfg" --out "$out/run" "${norm[@]}"
echo "training: $steps steps of batch $batch in $(( $(date +%s) - start )) s"
"$trainer" eval "$out/run" --data "${data[@]}" --json --sample-steps 1 > "$out/eval-k1.json"
"$trainer" eval "$out/run" --data "${data[@]}" --json --sample-steps 10 > "$out/eval-k10.json"
"$trainer" eval "$out/run" --data "${data[@]}" --json --sample-steps 10 --sample-noise 0 > "$out/eval-k10-noise0.json"
# The same samplers with the optimizer's raw weights: the moving average is passive, so these are what a run
# without it gives.
for k in 1 10; do
  "$trainer" eval "$out/run" --data "${data[@]}" --json --sample-steps $k --raw-weights > "$out/eval-k$k-raw.json"
done
python3 bench/learn_report.py "$out/run" "$out/eval-k1.json" "$out/eval-k10.json" "$out/eval-k10-noise0.json" \
  "$out/eval-k1-raw.json" "$out/eval-k10-raw.json" "${data[@]}"
