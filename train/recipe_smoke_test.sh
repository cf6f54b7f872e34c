#!/usr/bin/env bash
# CI run of the shipped models' whole recipe, scripts/train-detector.sh, at
# a few frames and steps (not of the models' quality: train/smoke_test.sh
# checks each trainer, this the script's wiring): every data set generated,
# the point-1 refiner and the edge refiner trained, the detector under two
# seeds, each with its second cycle, the choice between them through
# lapose eval, the install, the evaluations and the PyTorch-vs-C++ parity,
# in the script's present order, into a scratch folder. A flag renamed in a
# trainer, a step reordered or a path mistyped fails here in a minute or two
# instead of after two hours of training. The shipped files in models/ must come out untouched.
# Usage: train/recipe_smoke_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: recipe_smoke_test.sh PATH/TO/lapose}
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/.." && pwd)
work=$(mktemp -d /tmp/lapose-recipe-smoke.XXXXXX)
trap 'rm -rf "$work"' EXIT
shipped_before=$(md5sum "$repo"/models/*.onnx)
# Two sequences of four frames per set (the validation split takes every
# second); an untrained network's peaks are low, hence the export threshold
# of 0.01 (parity then has points to compare) and no validation guard.
LAPOSE="$lapose" LAPOSE_DATA="$work/data" LAPOSE_RUNS="$work/runs" LAPOSE_RESULTS="$work/results" \
  LAPOSE_MODELS_OUT="$work/models" GENERATE_ARGS="--frames 8 --width 480 --height 270 --sequence-frames 4 --quiet" \
  TRAIN_ARGS="--batch 4 --val-every-seq 2 --eval-every 2 --checkpoint-every 2 --log-every 1" \
  STEPS=2 REFINER_STEPS=2 EDGE_REFINER_STEPS=2 DETECTOR_SEEDS="10 11" DETECTOR_RESTART_STEPS=2 EXPORT_THRESHOLD=0.01 MIN_VAL_DETECTION=0 \
  bash "$repo/scripts/train-detector.sh" > "$work/recipe.log" 2>&1 || {
  rc=$?
  tail -40 "$work/recipe.log"
  echo "recipe_smoke_test: scripts/train-detector.sh exited $rc" >&2
  exit 1
}
for f in lapose-detector.onnx lapose-refiner.onnx lapose-edge-refiner.onnx; do
  test -s "$work/models/$f"
done
for seed in 10 11; do  # each seed's first cycle and its second
  test -s "$work/runs/detector-s$seed/checkpoint.pt"
  test -s "$work/runs/detector-s$seed-c2/model.onnx"
done
test -s "$work/results/detector-test/summary.json"
test -s "$work/results/detector-negatives/summary.json"
test -s "$work/results/detector-test/parity.json"
/usr/bin/python3 - "$work" <<'PY'
import filecmp, json, os, sys
w = sys.argv[1]
sel = json.load(open(f"{w}/results/detector-select/selection.json"))
chosen = sel["chosen_run"]
# Each seed's export names its own run's seed (the export command passes
# none; the metadata comes from the run's checkpoint).
import onnx
# The candidates are the second cycles, each started from its own seed's
# first cycle.
for seed in ("10", "11"):
    meta = {p.key: p.value for p in onnx.load(f"{w}/runs/detector-s{seed}-c2/model.onnx").metadata_props}
    assert meta["training_seed"] == seed, (seed, meta["training_seed"])
    assert meta["fine_tuned_from"] == f"{w}/runs/detector-s{seed}/checkpoint.pt", meta["fine_tuned_from"]
# Both seeds were scored and the installed detector is the chosen run's.
assert os.path.basename(chosen) in ("detector-s10-c2", "detector-s11-c2"), chosen
assert set(sel["candidates"]) == {"detector-s10-c2", "detector-s11-c2"}, sel["candidates"]
assert filecmp.cmp(f"{chosen}/model.onnx", f"{w}/models/lapose-detector.onnx", shallow=False)
assert filecmp.cmp(f"{w}/runs/refiner/model.onnx", f"{w}/models/lapose-refiner.onnx", shallow=False)
assert filecmp.cmp(f"{w}/runs/edge-refiner/model.onnx", f"{w}/models/lapose-edge-refiner.onnx", shallow=False)
# The final evaluation ran with the installed files, not the shipped ones.
s = json.load(open(f"{w}/results/detector-test/summary.json"))
assert os.path.realpath(f"{w}/models") in s["detector"], s["detector"]
# Parity had points to compare, and they agree.
p = json.load(open(f"{w}/results/detector-test/parity.json"))
assert p["points_compared"] > 0 and p["max_px"] < p["tolerance_px"], p
print("recipe smoke: chosen", os.path.basename(chosen), "| detector:", s["detector"][:120])
PY
shipped_after=$(md5sum "$repo"/models/*.onnx)
test "$shipped_before" = "$shipped_after"
echo "recipe_smoke_test: scripts/train-detector.sh ran end to end ($(grep -c . "$work/recipe.log") log lines)"
