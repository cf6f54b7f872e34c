#!/usr/bin/env bash
# Reproduces the shipped detector end to end, with fixed seeds:
#   1. generate the two training sets and the held-out test sets,
#   2. train the detector (resumes from runs/detector/checkpoint.pt if
#      interrupted), then the point-1 refiner (runs/refiner/checkpoint.pt),
#      then the edge refiner on its own three 1080p sets (one of quick
#      moves) and two small-frame sets upscaled to the working resolution,
#      with motion blur (runs/edge-refiner/),
#   3. export them to ONNX and install them as models/lapose-detector.onnx,
#      models/lapose-refiner.onnx and models/lapose-edge-refiner.onnx,
#   4. evaluate it through the C++ path (lapose eval / detect) and check
#      PyTorch-vs-C++ parity.
# About 1 h 55 min on a 2-core CPU (detector ~36 min, refiner ~61 min, edge
# refiner ~12 min; docs/detector.md), plus generating the data. Run from the repository
# root after building (cmake --build build). STEPS, REFINER_STEPS and
# EDGE_REFINER_STEPS override the step counts.
set -euo pipefail
cd "$(dirname "$0")/.."
lapose=./build/lapose
steps=${STEPS:-7000}
for c in train-a train-b train-edges train-edges-variety train-edges-640 train-edges-960 train-edges-fast detector-test detector-negatives; do
  if [ ! -f "data/$c/manifest.json" ]; then
    "$lapose" generate --config "configs/$c.yaml" --out "data/$c" --overwrite
  fi
done
# The small-frame sets as the tracker's geometry sees them (1280 wide).
for c in train-edges-640 train-edges-960; do
  [ -f "data/${c}up/ground_truth.csv" ] || /usr/bin/python3 train/upscale_dataset.py "data/$c" "data/${c}up" --width 1280
done
/usr/bin/python3 train/train_detector.py --data data/train-a --data data/train-b --out runs/detector \
  --cache runs/cache --steps "$steps" --batch 8 --lr 1.5e-3 --eval-every 1500 --checkpoint-every 500 \
  --log-every 100 --val-frames 300 --seed 7 --min-val-detection 0.3
# The shipped export: the threshold chosen on tool-free frames (models/README.md)
# and the input the C++ path runs at (320x192; trained at 384x224).
/usr/bin/python3 train/train_detector.py --data data/train-a --data data/train-b --out runs/detector \
  --cache runs/cache --steps "$steps" --export-only --confidence-threshold 0.15 --export-input 320 192
cp runs/detector/model.onnx models/lapose-detector.onnx
/usr/bin/python3 train/train_refiner.py --data data/train-a --data data/train-b --out runs/refiner --reference-width 960 \
  --steps "${REFINER_STEPS:-15000}" --batch 64 --lr 2e-3 --eval-every 1000 --log-every 100 --val-frames 600 --seed 11
cp runs/refiner/model.onnx models/lapose-refiner.onnx
# Exits 1 if the exported model and PyTorch differ by 0.1 px or more.
# Motion blur: the fast set (50 mm/s) and 30 % of the strips smeared across
# the side (models/README.md, "Motion blur").
/usr/bin/python3 train/train_edge_refiner.py --data data/train-edges --data data/train-edges-variety \
  --data data/train-edges-640up --data data/train-edges-960up --data data/train-edges-fast --test data/detector-test \
  --out runs/edge-refiner --steps "${EDGE_REFINER_STEPS:-8000}" --seed 13 --blur-fraction 0.3 --max-blur-px 16
cp runs/edge-refiner/model.onnx models/lapose-edge-refiner.onnx
"$lapose" eval --data data/detector-test --detector model --out results/detector-test
"$lapose" eval --data data/detector-negatives --detector model --out results/detector-negatives
"$lapose" detect --input data/detector-test --detector model --out results/detector-test/points.csv --max-frames 100 --max-instruments 1 \
  --orient-min-contrast 0 --detector-recheck-jump 0  # parity compares the networks alone, frame by frame
/usr/bin/python3 train/parity.py --checkpoint runs/detector/checkpoint.pt --refiner-checkpoint runs/refiner/checkpoint.pt \
  --input-size 320 192 --threshold 0.15 --input data/detector-test --cpp results/detector-test/points.csv \
  --out results/detector-test/parity.json
