#!/usr/bin/env bash
# Trains the shipped models end to end, with fixed seeds:
#   1. generate the two training sets, the held-out test sets and the
#      selection set (configs/detector-select.yaml),
#   2. train the point-1 refiner (resumes from runs/refiner/checkpoint.pt if
#      interrupted), then the edge refiner on its own three 1080p sets (one
#      of quick moves) and two small-frame sets upscaled to the working
#      resolution, with motion blur (runs/edge-refiner/), and the
#      small-frame edge refiner on four sets of frames 320-640 px wide
#      upscaled to the working resolution (runs/edge-refiner-small/), which
#      the pipeline gives frames upscaled 2.5x or more (512 px wide and under),
#   3. train the detector under the seeds of DETECTOR_SEEDS in turn
#      (default "10 11"; runs/detector-sSEED/, each resumable), each then
#      given a second cosine cycle of DETECTOR_RESTART_STEPS (default 3500)
#      from its weights, fresh optimizer and schedule
#      (runs/detector-sSEED-c2/, resumable; 0: none), until
#      DETECTOR_CANDIDATES of them (default 1) pass the trainer's
#      validation guard: a seed that fails it is followed by the next (none
#      passing: exit 3, nothing installed). Of those that pass, keep the
#      seed whose poses, through the whole C++ pipeline with the two
#      refiners above, are best on the selection set
#      (train/select_detector.py, which scores a lone candidate too). Why
#      the second cycle: in one cycle points 2-5 train on 2 of 6 seeds here
#      (7-12); the second cycle took seed 11, which had failed (validation
#      detection 4.7 %), to 99.4 %, and seed 10 from 88.8 to 97.8 %, its
#      poses' depth on eight test sets 0.319 -> 0.284 mm (models/README.md,
#      "A second cycle"). Why a next seed: on another CPU the same seed need
#      not give the same floats, so seed 10's luck need not carry over
#      there; seed 11 is the hedge, trained only when needed.
#      DETECTOR_CANDIDATES=2 trains both and chooses between them (the
#      recipe's default until 2026-12-24: seed 10 won, 0.603 against
#      0.609 mm capped mean, and the second seed costs about 40 minutes).
#      Why 10 and 11: the two whose second cycle was measured here (seed
#      7's was not),
#   4. say how each new file compares with the repository's shipped one
#      (train/compare_models.py: the same weights bit for bit, or how far
#      apart), then install the four as models/lapose-detector.onnx,
#      models/lapose-refiner.onnx, models/lapose-edge-refiner.onnx and
#      models/lapose-edge-refiner-small.onnx,
#   5. evaluate them through the C++ path (lapose eval / detect) and check
#      PyTorch-vs-C++ parity.
# On a 2-core CPU (measured 2026-12-24, from scratch, the steps in this
# order; all four again 2026-12-25 by this script, each giving the shipped
# weights bit for bit): the data 13 min, the point-1 refiner 30
# min, the edge refiner 49 min at --width 2 (27-32 min at the plain
# width; 24,000 steps: at 8,000 it measured worse through the
# pipeline, models/README.md "Three times as long"), the small-frame edge
# refiner 27 min (24,000 steps; models/README.md, "Small frames"; at 8,000
# worse too), the detector about 26 min per seed and 13 more for its
# second cycle, the choice and the checks a few minutes. Since the two
# edge refiners run with their threads pinned (below) they take 40 and 22
# min instead of 49 and 27, the same files. Run whole so (2026-12-25, on
# the data already made) the recipe took 2 h 11 min with one seed that
# passes, about 2 h 24 min with the data (models/README.md, "The present
# recipe run whole, its edge refiners pinned"), 40 minutes more for each
# further seed trained. Run from the
# repository root after building (cmake --build build). STEPS,
# REFINER_STEPS, EDGE_REFINER_STEPS, EDGE_REFINER_SMALL_STEPS and
# DETECTOR_RESTART_STEPS override the
# step counts, DETECTOR_SEEDS and DETECTOR_CANDIDATES the seeds.
#
# Where it reads and writes (defaults: the repository's data/, runs/,
# results/ and models/, and ./build/lapose): LAPOSE_DATA, LAPOSE_RUNS,
# LAPOSE_RESULTS, LAPOSE_MODELS_OUT, LAPOSE, and LAPOSE_PYTHON (the
# interpreter with Debian's PyTorch: /usr/bin/python3; checked at the
# start). GENERATE_ARGS is appended to
# every `lapose generate` (e.g. "--frames 8 --width 480 --height 270"),
# TRAIN_ARGS to every trainer's call (flags all three take: --batch,
# --val-every-seq, --eval-every, --checkpoint-every, --log-every),
# EXPORT_THRESHOLD replaces the exported confidence threshold (0.15, chosen
# on tool-free frames; parity then uses it too) and MIN_VAL_DETECTION the
# detector's validation guard (0.3). Those exist for the recipe's own
# end-to-end test (train/recipe_smoke_test.sh, in CTest): the whole script
# at a few frames and steps, installing into a scratch folder.
set -euo pipefail
cd "$(dirname "$0")/.."
lapose=${LAPOSE:-./build/lapose}
data=${LAPOSE_DATA:-data}
runs=${LAPOSE_RUNS:-runs}
results=${LAPOSE_RESULTS:-results}
models=${LAPOSE_MODELS_OUT:-models}
steps=${STEPS:-7000}
seeds=${DETECTOR_SEEDS:-10 11}
wanted=${DETECTOR_CANDIDATES:-1}
restart_steps=${DETECTOR_RESTART_STEPS:-3500}
if ! [[ "$seeds" =~ [0-9] ]]; then
  echo "train-detector.sh: DETECTOR_SEEDS='$seeds': give the detector's seeds to try, in order (default \"10 11\")" >&2
  exit 2
fi
if ! [[ "$wanted" =~ ^[1-9][0-9]*$ ]]; then
  echo "train-detector.sh: DETECTOR_CANDIDATES='$wanted': give how many seeds that pass the guard to choose among (1, 2, ...)" >&2
  exit 2
fi
threshold=${EXPORT_THRESHOLD:-0.15}
min_val_detection=${MIN_VAL_DETECTION:-0.3}
read -r -a generate_args <<< "${GENERATE_ARGS:-}"
read -r -a train_args <<< "${TRAIN_ARGS:-}"
# The trainers need Debian's PyTorch, ONNX and OpenCV under the system
# interpreter (the python3 first on PATH may be another): checked before
# anything is made, not 13 minutes in, after the data.
python=${LAPOSE_PYTHON:-/usr/bin/python3}
if ! "$python" -c 'import torch, onnx, cv2, numpy' > /dev/null 2>&1; then
  echo "train-detector.sh: $python cannot import torch, onnx, cv2 and numpy, which the trainers need:" \
    "install Debian's python3-torch python3-onnx python3-opencv python3-numpy (./scripts/install-deps.sh)" >&2
  exit 2
fi
if [ ! -x "$lapose" ]; then
  echo "train-detector.sh: no lapose binary at $lapose (build first: cmake --build build, or set LAPOSE)" >&2
  exit 2
fi
mkdir -p "$data" "$runs" "$results" "$models"
# The edge refiners' trainer, with its two PyTorch threads pinned one to a
# core, took 0.81x the time (the small-frame model) and 0.80x (the native one
# at --width 2) of the same runs unpinned, whole runs on this 2-core machine
# (2026-12-25; models/README.md, "Threads pinned to cores"), its files
# identical: the order of the arithmetic does not depend on
# where the threads run. The detector's and the point-1 refiner's trainers
# gained nothing from it, so only the edge refiners' calls get it. A binding already
# set in the environment (OMP_PROC_BIND, OMP_PLACES) is kept.
pinned=(env "OMP_PROC_BIND=${OMP_PROC_BIND:-close}" "OMP_PLACES=${OMP_PLACES:-cores}")
# A line before each long step, with the clock and the minutes so far, so
# that whoever watches a run of hours (or reads its log afterwards) sees
# where it is and where the time went; the trainers' own lines say how far
# each step has got.
recipe_start=$SECONDS
stage() {
  printf 'train-detector.sh: [%s, %d min in] %s\n' "$(date +%H:%M:%S)" $(((SECONDS - recipe_start) / 60)) "$*" >&2
}
stage "generating the data sets that are missing in $data/"
for c in train-a train-b train-edges train-edges-variety train-edges-640 train-edges-960 train-edges-fast \
  train-edges-320 train-edges-384 train-edges-480 detector-test detector-negatives detector-select; do
  if [ ! -f "$data/$c/manifest.json" ]; then
    "$lapose" generate --config "configs/$c.yaml" --out "$data/$c" --overwrite "${generate_args[@]}"
  fi
done
# The small-frame sets as the tracker's geometry sees them (1280 wide).
for c in train-edges-640 train-edges-960 train-edges-320 train-edges-384 train-edges-480; do
  [ -f "$data/${c}up/ground_truth.csv" ] || "$python" train/upscale_dataset.py "$data/$c" "$data/${c}up" --width 1280
done
stage "training the point-1 refiner ($runs/refiner/)"
# The point-1 refiner and the edge refiner first: the detector's seeds are
# chosen through the whole pipeline, with these two.
"$python" train/train_refiner.py --data "$data/train-a" --data "$data/train-b" --out "$runs/refiner" --reference-width 960 \
  --steps "${REFINER_STEPS:-15000}" --batch 64 --lr 2e-3 --eval-every 1000 --log-every 100 --val-frames 600 --seed 11 \
  "${train_args[@]}"
# Exits 1 if the exported model and PyTorch differ by 0.1 px or more.
# Motion blur: the fast set (50 mm/s) and 30 % of the strips smeared across
# the side (models/README.md, "Motion blur"). Twice the channels (--width 2):
# the per-scene lean that biases depth drops with it (models/README.md,
# "Twice as wide").
stage "training the edge refiner ($runs/edge-refiner/, with ${pinned[*]:1})"
"${pinned[@]}" "$python" train/train_edge_refiner.py --data "$data/train-edges" --data "$data/train-edges-variety" \
  --data "$data/train-edges-640up" --data "$data/train-edges-960up" --data "$data/train-edges-fast" --test "$data/detector-test" \
  --out "$runs/edge-refiner" --steps "${EDGE_REFINER_STEPS:-24000}" --seed 13 --blur-fraction 0.3 --max-blur-px 16 \
  --width 2 "${train_args[@]}"
# Frames upscaled 2.5x or more get their own edge refiner: their sides are
# blurs that the native one places too far in (384x288: depth 3.8 % too far;
# models/README.md, "Small frames"). The native sets are left out: trained
# on both kinds, one model cost the native frames a quarter of their depth
# accuracy.
stage "training the small-frame edge refiner ($runs/edge-refiner-small/, with ${pinned[*]:1})"
"${pinned[@]}" "$python" train/train_edge_refiner.py --data "$data/train-edges-320up" --data "$data/train-edges-384up" \
  --data "$data/train-edges-480up" --data "$data/train-edges-640up" --test "$data/detector-test" \
  --out "$runs/edge-refiner-small" --steps "${EDGE_REFINER_SMALL_STEPS:-24000}" --seed 17 --blur-fraction 0.3 \
  --max-blur-px 16 "${train_args[@]}"
# The detector under each seed of DETECTOR_SEEDS (each resumes from its own
# runs/detector-sSEED/checkpoint.pt), then its second cycle. The guard
# judges the last cycle: a run whose final validation finds >= 2 points on
# fewer than 30 % of the tool frames exits 3 (seed 8 did: 2.2 %) and is
# left out of the choice; a first cycle that would fail it is what the
# second cycle is for (seed 11: 4.7 % after the first, 99.4 % after the
# second), so it is not judged.
first_guard=$min_val_detection
[ "$restart_steps" -gt 0 ] && first_guard=0
# One detector cycle: OUT STEPS GUARD [more trainer flags]. Exit status 3
# (the guard failed; the trainer left OUT/guard_failed, which the choice
# reads) lets the recipe go on; any other failure stops it.
train_cycle() {
  local out=$1 cycle_steps=$2 guard=$3 rc=0
  shift 3
  "$python" train/train_detector.py --data "$data/train-a" --data "$data/train-b" --out "$out" \
    --cache "$runs/cache" --steps "$cycle_steps" --batch 8 --lr 1.5e-3 --eval-every 1500 --checkpoint-every 500 \
    --log-every 100 --val-frames 300 --min-val-detection "$guard" "$@" "${train_args[@]}" || rc=$?
  [ "$rc" -eq 0 ] || [ "$rc" -eq 3 ] || exit "$rc"
}
candidates=()
passed=0
for seed in $seeds; do
  # Enough seeds have passed the guard: the rest are not trained.
  [ "$passed" -ge "$wanted" ] && break
  run=$runs/detector-s$seed
  stage "training the detector, seed $seed, first cycle ($run/)"
  train_cycle "$run" "$steps" "$first_guard" --seed "$seed"
  run_steps=$steps
  if [ "$restart_steps" -gt 0 ]; then
    # --init is ignored once $run-c2 has a checkpoint of its own (resume).
    stage "training the detector, seed $seed, second cycle ($run-c2/)"
    train_cycle "$run-c2" "$restart_steps" "$min_val_detection" --seed "$seed" --init "$run/checkpoint.pt"
    run=$run-c2
    run_steps=$restart_steps
  fi
  # The shipped export: the threshold chosen on tool-free frames (models/README.md)
  # and the input the C++ path runs at (320x192; trained at 384x224).
  "$python" train/train_detector.py --data "$data/train-a" --data "$data/train-b" --out "$run" \
    --cache "$runs/cache" --steps "$run_steps" --export-only --confidence-threshold "$threshold" --export-input 320 192 \
    "${train_args[@]}"
  candidates+=(--candidate "$run")
  if [ -e "$run/guard_failed" ]; then
    stage "seed $seed failed the validation guard ($(cat "$run/guard_failed")); next seed"
  else
    passed=$((passed + 1))
  fi
done
if [ "$passed" -eq 0 ]; then
  echo "train-detector.sh: no seed of DETECTOR_SEEDS ($seeds) gave a detector that passes the validation guard" \
    "(MIN_VAL_DETECTION $min_val_detection; each run's reason in $runs/detector-sSEED*/guard_failed): nothing installed;" \
    "try further seeds, e.g. DETECTOR_SEEDS=\"12 13\"" >&2
  exit 3
fi
if [ "$passed" -lt "$wanted" ]; then
  stage "only $passed of the DETECTOR_CANDIDATES $wanted seeds wanted passed the guard; choosing among those"
fi
stage "choosing among the seeds on $data/detector-select"
# The seed whose poses are best on the selection set (capped mean tip error;
# train/select_detector.py), a set no training or test set shares.
"$python" train/select_detector.py --data "$data/detector-select" --refiner "$runs/refiner/model.onnx" \
  --edge-refiner "$runs/edge-refiner/model.onnx" --edge-refiner-small "$runs/edge-refiner-small/model.onnx" \
  "${candidates[@]}" --out "$results/detector-select" --lapose "$lapose"
chosen=$("$python" -c 'import json, sys; print(json.load(open(sys.argv[1]))["chosen_run"])' \
  "$results/detector-select/selection.json")
# Each new file against the repository's shipped one, before the install
# may replace it: the same weights bit for bit (its metadata names this
# run's folders, so md5sum alone would differ), or how far apart.
"$python" train/compare_models.py "$chosen/model.onnx" models/lapose-detector.onnx \
  "$runs/refiner/model.onnx" models/lapose-refiner.onnx "$runs/edge-refiner/model.onnx" models/lapose-edge-refiner.onnx \
  "$runs/edge-refiner-small/model.onnx" models/lapose-edge-refiner-small.onnx | sed 's/^/train-detector.sh: /' >&2
cp "$chosen/model.onnx" "$models/lapose-detector.onnx"
cp "$runs/refiner/model.onnx" "$models/lapose-refiner.onnx"
cp "$runs/edge-refiner/model.onnx" "$models/lapose-edge-refiner.onnx"
cp "$runs/edge-refiner-small/model.onnx" "$models/lapose-edge-refiner-small.onnx"
echo "train-detector.sh: installed $chosen/model.onnx and the three refiners in $models/" >&2
# `--detector model` and its companions resolve in $models from here on.
export LAPOSE_MODEL_DIR
LAPOSE_MODEL_DIR=$(cd "$models" && pwd)
stage "evaluating the installed models and checking PyTorch-vs-C++ parity"
"$lapose" eval --data "$data/detector-test" --detector model --out "$results/detector-test"
"$lapose" eval --data "$data/detector-negatives" --detector model --out "$results/detector-negatives"
"$lapose" detect --input "$data/detector-test" --detector model --out "$results/detector-test/points.csv" --max-frames 100 --max-instruments 1 \
  --orient-min-contrast 0 --detector-recheck-jump 0  # parity compares the networks alone, frame by frame
"$python" train/parity.py --checkpoint "$chosen/checkpoint.pt" --refiner-checkpoint "$runs/refiner/checkpoint.pt" \
  --input-size 320 192 --threshold "$threshold" --input "$data/detector-test" --cpp "$results/detector-test/points.csv" \
  --out "$results/detector-test/parity.json"
stage "done"
