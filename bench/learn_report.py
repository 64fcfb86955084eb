"""Prints the figures of bench/learn.sh: held-out MSE vs the baselines, training loss per embodiment.

Usage: learn_report.py RUN EVAL.json [EVAL.json ...] DATASET...  (one `eval --json` report per sampler K;
the targets are checked on the first, the others are printed beside it)."""

import json
import sys
from pathlib import Path

run = Path(sys.argv[1])
reports = [json.loads(Path(a).read_text()) for a in sys.argv[2:] if a.endswith(".json")]
datasets = [a for a in sys.argv[2:] if not a.endswith(".json")]
names = {}
for d in datasets:
    for e in json.loads((Path(d) / "manifest.json").read_text())["codebook"]["embodiments"]:
        names[str(e["id"])] = e["name"]

ok = True
for i, report in enumerate(reports):
    o = report["overall"]
    ratio = o["mse"] / o["mean_chunk_mse"]
    noise = report.get("sample_noise", 1.0)
    weights = {"ema": "moving-average", "raw": "raw"}.get(report.get("weights", "raw"), "?")
    print(f"held-out samples: {o['samples']}, {weights} weights, K = {report['sample_steps']} Euler steps, "
          f"starting noise x {noise:g} (normalized units)" + ("" if i == 0 else ", printed beside the first, not checked"))
    print(f"{'group':<22} {'samples':>7} {'mse':>8} {'hold-state':>10} {'mean-chunk':>10} {'mse/mean':>8}")
    for name, m in [("overall", o)] + sorted(report["per_embodiment"].items()):
        r = m["mse"] / m["mean_chunk_mse"] if m["mean_chunk_mse"] > 0 else float("nan")
        print(f"{name:<22} {m['samples']:>7} {m['mse']:>8.4f} {m['hold_state_mse']:>10.4f} "
              f"{m['mean_chunk_mse']:>10.4f} {r:>8.3f}")
    passed = ratio < 0.5 and o["mse"] < o["hold_state_mse"]
    print(f"target: mse < 0.5 x mean-chunk: {ratio:.3f} -> {'PASS' if ratio < 0.5 else 'FAIL'}; "
          f"mse < hold-state: {o['mse']:.4f} vs {o['hold_state_mse']:.4f} -> "
          f"{'PASS' if o['mse'] < o['hold_state_mse'] else 'FAIL'}")
    if i == 0:
        ok &= passed

lines = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines() if line.strip()]
n = len(lines)
k = max(1, n // 5)
print(f"training loss per embodiment: mean of the batches holding it in the first and last {k} of {n} steps")
for e in sorted({e for line in lines for e in line["per_embodiment"]}, key=lambda e: names.get(e, e)):
    early = [line["per_embodiment"][e] for line in lines[:k] if e in line["per_embodiment"]]
    late = [line["per_embodiment"][e] for line in lines[-k:] if e in line["per_embodiment"]]
    if not early or not late:
        print(f"  {names.get(e, e):<22} too few batches ({len(early)} early, {len(late)} late)")
        ok = False
        continue
    a, b = sum(early) / len(early), sum(late) / len(late)
    print(f"  {names.get(e, e):<22} {a:.4f} -> {b:.4f} ({len(early)}/{len(late)} batches) "
          f"{'falls' if b < a else 'DOES NOT FALL'}")
    ok &= b < a
held = [(line["step"], line["heldout"]) for line in lines if line.get("heldout")]
if held:
    print("validation during training ([train.validation]: moving-average weights, the first held-out batches,"
          " the same draws each time)")
    print(f"  {'step':>6} {'samples':>8} {'flow loss':>10} {'K=1 mse':>8}")
    for step, h in held:
        print(f"  {step:>6} {h['samples']:>8} {h['flow_loss']:>10.4f} {h['mse']:>8.4f}")
print("all targets met" if ok else "some targets missed")
