#!/usr/bin/env bash
# Reproduces the shipped detector end to end, with fixed seeds:
#   1. generate the two training sets and the held-out test sets,
#   2. train (resumes from runs/detector/checkpoint.pt if interrupted),
#   3. export to ONNX and install it as models/lapose-detector.onnx,
#   4. evaluate it through the C++ path (lapose eval / detect) and check
#      PyTorch-vs-C++ parity.
# About 1.5-2 h on a 2-core CPU (docs/detector.md). Run from the repository
# root after building (cmake --build build). STEPS overrides the step count.
set -euo pipefail
cd "$(dirname "$0")/.."
lapose=./build/lapose
steps=${STEPS:-7000}
for c in train-a train-b detector-test detector-negatives; do
  if [ ! -f "data/$c/manifest.json" ]; then
    "$lapose" generate --config "configs/$c.yaml" --out "data/$c" --overwrite
  fi
done
/usr/bin/python3 train/train_detector.py --data data/train-a --data data/train-b --out runs/detector \
  --cache runs/cache --steps "$steps" --batch 8 --lr 1.5e-3 --eval-every 1500 --checkpoint-every 500 \
  --log-every 100 --val-frames 300 --seed 7
cp runs/detector/model.onnx models/lapose-detector.onnx
"$lapose" eval --data data/detector-test --detector model --out results/detector-test
"$lapose" eval --data data/detector-negatives --detector model --out results/detector-negatives
"$lapose" detect --input data/detector-test --detector model --out results/detector-test/points.csv --max-frames 100 --max-instruments 1
/usr/bin/python3 train/parity.py --checkpoint runs/detector/checkpoint.pt --input data/detector-test \
  --cpp results/detector-test/points.csv --out results/detector-test/parity.json
