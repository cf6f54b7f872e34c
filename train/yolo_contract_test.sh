#!/usr/bin/env bash
# The YOLO-style detector contract (docs/detector.md) end to end through
# `lapose detect`: two stand-in ONNX models whose output is a fixed set of
# boxes (the two layouts the contract accepts, [1, N, 10] with objectness
# and [1, 9, N] without), exported by Debian's PyTorch, run on blank 1080p
# frames at --yolo-input 640 384 (letterboxed at the centre: scale 1/3, 12 px
# of padding above). Each point must come back at its best box's centre,
# mapped through that letterbox, the best box must win over weaker ones of
# its class, a class below the threshold must be absent, and the spacing
# given by --yolo-point-spacing-mm must reach lapose track's configuration.
# Usage: train/yolo_contract_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: yolo_contract_test.sh PATH/TO/lapose}
work=$(mktemp -d /tmp/lapose-yolo-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
/usr/bin/python3 - "$work" <<'PY'
import os, sys
import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
import cv2

work = sys.argv[1]
os.makedirs(f"{work}/frames")
for i in range(2):
    cv2.imwrite(f"{work}/frames/{i:06d}.png", np.full((1080, 1920, 3), 60, np.uint8))
fs = cv2.FileStorage(f"{work}/cam.yaml", cv2.FILE_STORAGE_WRITE)
fs.write("image_width", 1920)
fs.write("image_height", 1080)
fs.write("camera_matrix", np.array([[1250.0, 0, 959.5], [0, 1250.0, 539.5], [0, 0, 1]]))
fs.write("distortion_coefficients", np.zeros((1, 5)))
fs.release()

# Boxes in input pixels of the 640x384 letterbox. Class k's best box is box
# k; boxes 5-6 are weaker rivals of classes 0 and 2 elsewhere; class 3's only
# box scores below the default threshold (0.25), so point 4 is absent.
best = [(100.0, 50.0), (210.5, 100.25), (320.0, 150.0), (430.0, 200.0), (539.75, 371.5)]
v5 = np.zeros((7, 10), np.float32)
for k, (cx, cy) in enumerate(best):
    v5[k, :4] = (cx, cy, 20, 20)
    v5[k, 4] = 0.9                      # objectness
    v5[k, 5 + k] = 0.2 if k == 3 else 0.8  # score 0.72 (0.18 for class 3)
v5[5, :6] = (600, 20, 20, 20, 0.5, 0.9)   # class 0, score 0.45 < 0.72
v5[6, :4] = (20, 300, 20, 20)
v5[6, 4], v5[6, 7] = 0.6, 0.9             # class 2, score 0.54 < 0.72
v8 = np.zeros((9, 7), np.float32)        # (cx, cy, w, h, 5 class scores) x N
v8[:4, :] = v5[:, :4].T
v8[4:, :] = (v5[:, 4:5] * v5[:, 5:]).T   # the same scores, without objectness


class Fixed(nn.Module):
    """Outputs `boxes` whatever the frame. The input still flows through, as
    128-px cells (5 x 3 of them at 640 x 384), so the graph has the
    contract's input and, like a real export, runs at that size only."""

    def __init__(self, boxes):
        super().__init__()
        self.shape = boxes.shape
        self.fc = nn.Linear(3 * 5 * 3, boxes.size)
        nn.init.zeros_(self.fc.weight)
        with torch.no_grad():
            self.fc.bias.copy_(torch.from_numpy(boxes.reshape(-1)))

    def forward(self, x):
        y = F.avg_pool2d(x, 128).flatten(1)
        return self.fc(y).reshape(1, *self.shape)


for name, boxes in (("v5", v5), ("v8", v8)):
    torch.onnx.export(Fixed(boxes).eval(), torch.zeros(1, 3, 384, 640), f"{work}/{name}.onnx", opset_version=11,
                      input_names=["images"], output_names=["output"])
# Frame pixel = (input px - pad) / s - 0.5 (box coordinates are continuous).
s, pad_y = 1 / 3, 12.0
with open(f"{work}/expected.csv", "w") as f:
    for k, (cx, cy) in enumerate(best):
        f.write(f"{k + 1},{cx / s - 0.5},{(cy - pad_y) / s - 0.5},{0 if k == 3 else 0.72}\n")
PY
for layout in v5 v8; do
  "$lapose" detect --input "$work/frames" --out "$work/$layout.csv" --detector "$work/$layout.onnx" \
    --detector-format yolo --yolo-input 640 384 --refiner none --orient-min-contrast 0 --quiet
  /usr/bin/python3 - "$work/$layout.csv" "$work/expected.csv" "$layout" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) == 2, f"{sys.argv[3]}: {len(rows)} rows, expected 2"
for line in open(sys.argv[2]):
    k, u, v, conf = line.strip().split(",")
    k, u, v, conf = int(k), float(u), float(v), float(conf)
    for r in rows:
        got_conf = float(r[f"p{k}_conf"])
        if conf == 0:
            assert got_conf == 0, f"{sys.argv[3]}: point {k} should be absent (below the threshold), conf {got_conf}"
            continue
        du, dv = float(r[f"p{k}_u"]) - u, float(r[f"p{k}_v"]) - v
        assert abs(du) < 1e-3 and abs(dv) < 1e-3, f"{sys.argv[3]}: point {k} off by ({du}, {dv}) px"
        assert abs(got_conf - conf) < 1e-4, f"{sys.argv[3]}: point {k} confidence {got_conf}, expected {conf}"
print(f"{sys.argv[3]}: every point at its best box's centre through the letterbox")
PY
done
# The spacing flag reaches the tracker's configuration; bad values are refused.
"$lapose" track --input "$work/frames" --detector "$work/v5.onnx" --detector-format yolo --yolo-input 640 384 \
  --yolo-point-spacing-mm 12.5 --print-config json > "$work/config.json"
grep -q '"yolo_point_spacing_mm": 12.5' "$work/config.json" || { echo "spacing not in the configuration"; exit 1; }
grep -q '"yolo_input_height": 384' "$work/config.json" || { echo "input size not in the configuration"; exit 1; }
if "$lapose" detect --input "$work/frames" --out "$work/bad.csv" --detector "$work/v5.onnx" --detector-format yolo \
    --yolo-input 630 384 2> "$work/err.txt"; then
  echo "a YOLO input that is not a multiple of 32 was accepted"; exit 1
fi
grep -q "multiples of 32" "$work/err.txt" || { cat "$work/err.txt"; exit 1; }
# A model run at another size than it was exported for: named at load.
if "$lapose" detect --input "$work/frames" --out "$work/bad.csv" --detector "$work/v5.onnx" --detector-format yolo \
    --yolo-input 320 320 2> "$work/err3.txt"; then
  echo "a YOLO model run at the wrong input size was accepted"; exit 1
fi
grep -q "give the size it was exported for" "$work/err3.txt" || { cat "$work/err3.txt"; exit 1; }
# Detector views are a heatmap model's: refused for a YOLO model, not ignored.
if "$lapose" detect --input "$work/frames" --out "$work/bad.csv" --detector "$work/v5.onnx" --detector-format yolo \
    --yolo-input 640 384 --detector-views 2 2> "$work/err4.txt"; then
  echo "--detector-views 2 with a YOLO model was accepted"; exit 1
fi
grep -q "views are for lapose heatmap models" "$work/err4.txt" || { cat "$work/err4.txt"; exit 1; }
# The segmentation contour needs a shaft mask, which a YOLO model has not:
# refused before any frame, with what to do instead.
if "$lapose" track --input "$work/frames" --detector "$work/v5.onnx" --detector-format yolo --yolo-input 640 384 \
    --camera "$work/cam.yaml" --contour segmentation --csv "$work/t.csv" 2> "$work/err2.txt"; then
  echo "--contour segmentation with a maskless YOLO model was accepted"; exit 1
fi
grep -q "use --contour canny_chroma" "$work/err2.txt" || { cat "$work/err2.txt"; exit 1; }
echo "yolo contract: ok"
