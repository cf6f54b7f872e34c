#!/usr/bin/env bash
# CI run of the shipped models' whole recipe, scripts/train-detector.sh, at
# a few frames and steps (not of the models' quality: train/smoke_test.sh
# checks each trainer, this the script's wiring): every data set generated,
# the point-1 refiner and the two edge refiners trained, the detector under two
# seeds (DETECTOR_CANDIDATES=2), each with its second cycle, the choice
# between them through lapose eval, the install, the evaluations and the
# PyTorch-vs-C++ parity, in the script's present order, into a scratch
# folder; then, resuming on the same folders, the default through
# `lapose train` (seed 10 passes, seed 11 is never trained, seed 10 is
# installed) and a guard that no seed
# passes (each tried, exit 3, nothing installed); before all that, settings
# the script cannot use must be refused (exit 2). A flag renamed in a
# trainer, a step reordered or a path mistyped fails here in a minute or two
# instead of after two hours of training. The shipped files in models/ must
# come out untouched.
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
# of 0.01 (parity then has points to compare) and no validation guard
# (MIN_VAL_DETECTION 0) unless the caller gives one. recipe MODELS_OUT LOG
# [VAR=VALUE...] runs the script into $work with those settings.
small=(GENERATE_ARGS="--frames 8 --width 480 --height 270 --sequence-frames 4 --quiet"
  TRAIN_ARGS="--batch 4 --val-every-seq 2 --eval-every 2 --checkpoint-every 2 --log-every 1"
  STEPS=2 REFINER_STEPS=2 EDGE_REFINER_STEPS=2 EDGE_REFINER_SMALL_STEPS=2 DETECTOR_RESTART_STEPS=2 EXPORT_THRESHOLD=0.01 MIN_VAL_DETECTION=0)
recipe() {
  local models_out=$1 log=$2
  shift 2
  env LAPOSE="$lapose" LAPOSE_DATA="$work/data" LAPOSE_RUNS="$work/runs" LAPOSE_RESULTS="$work/results" \
    LAPOSE_MODELS_OUT="$models_out" "${small[@]}" DETECTOR_SEEDS="10 11" "$@" bash "$repo/scripts/train-detector.sh" \
    > "$log" 2>&1
}
# The same through `lapose train`: its flags give the folders, the seeds
# and the trainers' threads (appended to TRAIN_ARGS), LAPOSE is the binary
# itself. recipe_cli MODELS_OUT LOG [lapose train flags...]
recipe_cli() {
  local models_out=$1 log=$2
  shift 2
  env -u LAPOSE "${small[@]}" "$lapose" train --data "$work/data" --runs "$work/runs" --results "$work/results" \
    --models-out "$models_out" --seeds "10 11" "$@" > "$log" 2>&1
}
# The steps a log announces, folders and the clock left out.
steps_of() { grep 'train-detector.sh: \[' "$1" | sed -E 's/.*min in\] //; s/ \(.*\)$//; s/ (in|on) [^ ]*$//'; }
# Settings the script cannot use, and an interpreter without PyTorch, are
# refused before it starts (exit 2).
for bad in "DETECTOR_CANDIDATES=0" "DETECTOR_CANDIDATES=two" "DETECTOR_SEEDS= " "LAPOSE_PYTHON=/bin/false"; do
  rc=0
  recipe "$work/models-bad" "$work/recipe-bad.log" "$bad" || rc=$?
  if [ "$rc" -ne 2 ] || [ -e "$work/data" ]; then
    cat "$work/recipe-bad.log" >&2
    echo "recipe_smoke_test: with $bad the script exited $rc (expected 2, before it made anything)" >&2
    exit 1
  fi
done
# Both seeds trained and chosen between (DETECTOR_CANDIDATES=2).
recipe "$work/models" "$work/recipe.log" DETECTOR_CANDIDATES=2 || {
  rc=$?
  tail -40 "$work/recipe.log"
  echo "recipe_smoke_test: scripts/train-detector.sh exited $rc" >&2
  exit 1
}
# Each long step announced, in this order, and the end reached (folders
# and the clock left out).
diff <(steps_of "$work/recipe.log") - <<'STEPS' || {
generating the data sets that are missing
training the point-1 refiner
training the edge refiner
training the small-frame edge refiner
training the detector, seed 10, first cycle
training the detector, seed 10, second cycle
training the detector, seed 11, first cycle
training the detector, seed 11, second cycle
choosing among the seeds
evaluating the installed models and checking PyTorch-vs-C++ parity
done
STEPS
  echo "recipe_smoke_test: the recipe's step lines (above: < the log, > expected) are not the expected ones" >&2
  exit 1
}
for f in lapose-detector.onnx lapose-refiner.onnx lapose-edge-refiner.onnx lapose-edge-refiner-small.onnx; do
  test -s "$work/models/$f"
done
# Both edge refiners train with their threads pinned (unless the caller's
# environment set a binding), and their step lines say so.
binding="OMP_PROC_BIND=${OMP_PROC_BIND:-close} OMP_PLACES=${OMP_PLACES:-cores}"
if [ "$(grep -c "edge refiner (.*, with $binding)\$" "$work/recipe.log")" -ne 2 ]; then
  grep 'edge refiner (' "$work/recipe.log" >&2 || true
  echo "recipe_smoke_test: expected both edge refiners' step lines to name the binding $binding" >&2
  exit 1
fi
# Before the install each new file was compared with the shipped one; a
# few steps of training do not give the shipped weights.
if [ "$(grep -c '^train-detector.sh: .* against models/lapose-[a-z-]*\.onnx: weights differ: ' "$work/recipe.log")" -ne 4 ]; then
  grep 'against models/' "$work/recipe.log" >&2 || true
  echo "recipe_smoke_test: expected four lines comparing the new files with the shipped ones (weights differ)" >&2
  exit 1
fi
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
assert filecmp.cmp(f"{w}/runs/edge-refiner-small/model.onnx", f"{w}/models/lapose-edge-refiner-small.onnx",
                   shallow=False)
# The native edge refiner is the twice-as-wide network, the small-frame one
# the plain network (models/README.md, "Twice as wide").
edge_meta = {p.key: p.value for p in onnx.load(f"{w}/models/lapose-edge-refiner.onnx").metadata_props}
small_meta = {p.key: p.value for p in onnx.load(f"{w}/models/lapose-edge-refiner-small.onnx").metadata_props}
assert edge_meta.get("network_width") == "2" and "network_width" not in small_meta, (edge_meta, small_meta)
# The final evaluation ran with the installed files, not the shipped ones.
s = json.load(open(f"{w}/results/detector-test/summary.json"))
assert os.path.realpath(f"{w}/models") in s["detector"], s["detector"]
# Parity had points to compare, and they agree.
p = json.load(open(f"{w}/results/detector-test/parity.json"))
assert p["points_compared"] > 0 and p["max_px"] < p["tolerance_px"], p
print("recipe smoke: chosen", os.path.basename(chosen), "| detector:", s["detector"][:120])
PY
# The default (one seed that passes is enough), through lapose train: run
# again on the same folders (every trainer resumes at its last step), seed
# 11 is not looked at, and seed 10's second cycle, the one candidate, is
# installed.
recipe_cli "$work/models-one" "$work/recipe-one.log" --threads 2 || {
  tail -40 "$work/recipe-one.log"
  echo "recipe_smoke_test: lapose train (scripts/train-detector.sh) with one candidate failed" >&2
  exit 1
}
grep -q "^lapose train: LAPOSE_MODELS_OUT=$work/models-one\$" "$work/recipe-one.log"
grep -q "^lapose train: TRAIN_ARGS=--batch 4 .* --threads 2\$" "$work/recipe-one.log"
if steps_of "$work/recipe-one.log" | grep -q 'seed 11'; then
  steps_of "$work/recipe-one.log" >&2
  echo "recipe_smoke_test: with DETECTOR_CANDIDATES 1 and seed 10 passing, seed 11 was trained" >&2
  exit 1
fi
cmp "$work/runs/detector-s10-c2/model.onnx" "$work/models-one/lapose-detector.onnx"
/usr/bin/python3 -c 'import json, sys; c = json.load(open(sys.argv[1]))["candidates"]; assert list(c) == ["detector-s10-c2"], c' \
  "$work/results/detector-select/selection.json"
# No seed passes a guard no run can meet: each seed is tried in turn, the
# script exits 3 and says so, nothing is installed.
rc=0
recipe "$work/models-none" "$work/recipe-none.log" MIN_VAL_DETECTION=1.01 || rc=$?
if [ "$rc" -ne 3 ] || ! grep -q 'no seed of DETECTOR_SEEDS (10 11) gave a detector that passes' "$work/recipe-none.log" ||
  [ "$(steps_of "$work/recipe-none.log" | grep -c 'failed the validation guard')" -ne 2 ] ||
  [ -e "$work/models-none/lapose-detector.onnx" ]; then
  tail -20 "$work/recipe-none.log"
  echo "recipe_smoke_test: with no seed passing the guard the script exited $rc (expected 3, both seeds tried, nothing installed)" >&2
  exit 1
fi
shipped_after=$(md5sum "$repo"/models/*.onnx)
test "$shipped_before" = "$shipped_after"
echo "recipe_smoke_test: scripts/train-detector.sh ran end to end ($(grep -c . "$work/recipe.log") log lines)"
