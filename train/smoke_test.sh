#!/usr/bin/env bash
# CI smoke run of the detector tool chain (not of the shipped model's
# quality): a tiny generated dataset, a few training steps, ONNX export,
# C++ inference through OpenCV DNN, and PyTorch-vs-C++ parity (< 0.1 px);
# the same for the offset head (train_offsets.py), the /4 head
# (train_quarter_head.py) and the point-1 refiner (train_refiner.py) on top
# of the detector,
# and the edge refiner (train_edge_refiner.py: its own PyTorch-vs-OpenCV-DNN
# parity, then through lapose eval).
# Usage: train/smoke_test.sh PATH/TO/lapose
set -euo pipefail
# (One check a line: under set -e a failing test that is not the last of
# an && list would not stop the script.)
lapose=${1:?usage: smoke_test.sh PATH/TO/lapose}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d /tmp/lapose-train-smoke.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$lapose" generate --out "$work/data" --frames 16 --width 480 --height 270 --sequence-frames 4 --seed 5 --quiet
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/run" --steps 6 --batch 2 \
  --eval-every 3 --checkpoint-every 3 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1
test -s "$work/run/model.onnx"
test -s "$work/run/curves.png"
test -s "$work/run/train_log.csv"
# Resume: a second call continues from the checkpoint instead of starting over.
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/run" --steps 8 --batch 2 \
  --eval-every 100 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1 | tee "$work/resume.log"
grep -q "resumed from .* at step 6" "$work/resume.log"
# The recipe's guard: a run whose validation finds too few points exits 3
# after its export (here a bar no run can pass: the finished run again).
rc=0
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/run" --steps 8 --batch 2 \
  --val-every-seq 2 --val-frames 8 --seed 1 --min-val-detection 1.01 > "$work/guard.log" || rc=$?
test "$rc" -eq 3
grep -q "is under --min-val-detection" "$work/guard.log"
test -s "$work/run/model.onnx"
grep -q "is under --min-val-detection" "$work/run/guard_failed"  # the mark train/select_detector.py reads
# The same run again without the bar passes and takes the mark away.
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/run" --steps 8 --batch 2 \
  --val-every-seq 2 --val-frames 8 --seed 1 > /dev/null
test ! -e "$work/run/guard_failed"
# Stopped and resumed, a run gives the uninterrupted run's model bit for bit
# (the checkpoint holds the augmentation stream's state): each trainer of a
# shipped model, run straight through and with --stop-after then resumed.
same_model_when_resumed() {  # TRAINER STOP_STEP ARGS...
  local trainer=$1 stop=$2 name
  shift 2
  name=$(basename "$trainer" .py)
  /usr/bin/python3 "$here/$trainer" "$@" --out "$work/$name-straight" > /dev/null
  /usr/bin/python3 "$here/$trainer" "$@" --out "$work/$name-resumed" --stop-after "$stop" | tee "$work/$name-stop.log"
  grep -q "stopped at step $stop (--stop-after)" "$work/$name-stop.log"
  test ! -e "$work/$name-resumed/model.onnx"
  /usr/bin/python3 "$here/$trainer" "$@" --out "$work/$name-resumed" | tee "$work/$name-resume.log"
  grep -q "at step $stop, its random state restored" "$work/$name-resume.log"
  cmp "$work/$name-straight/model.onnx" "$work/$name-resumed/model.onnx"
}
same_model_when_resumed train_detector.py 2 --data "$work/data" --steps 6 --batch 2 --eval-every 3 --checkpoint-every 3 \
  --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1
same_model_when_resumed train_refiner.py 1 --data "$work/data" --steps 4 --batch 4 --eval-every 2 --checkpoint-every 2 \
  --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1
same_model_when_resumed train_edge_refiner.py 3 --data "$work/data" --steps 6 --batch 16 --strips-per-side 4 --eval-every 2 \
  --checkpoint-every 2 --log-every 1 --val-every-seq 2 --seed 1 --blur-fraction 0.5
# Targets stretched along the shaft (--along-sigma-growth): point 1 stays
# round, point k's Gaussian grows along the points' line only, each peaks
# at its point; a run with them trains and exports.
/usr/bin/python3 - "$here" <<'PY'
import sys
sys.path.insert(0, sys.argv[1])
import numpy as np
import lapose_detector as ld
pts = np.array([[100, 100], [140, 100], [180, 100], [220, 100], [260, 100]], np.float32)
pres = np.ones(5, bool)
round_t, long_t = ld.heatmap_targets(pts, pres), ld.heatmap_targets(pts, pres, 2.0)
assert np.array_equal(round_t[0], long_t[0])
for k in range(1, 5):
    iy, ix = np.unravel_index(long_t[k].argmax(), long_t[k].shape)
    cx, cy = (pts[k] + 0.5) / ld.STRIDE - 0.5
    assert abs(ix - cx) <= 1 and abs(iy - cy) <= 1, (k, ix, iy)
    row, col = long_t[k][int(round(cy))], long_t[k][:, int(round(cx))]
    assert (row > 0.5).sum() > (col > 0.5).sum() + 2 * k, k  # longer along the line than across
    assert (col > 0.5).sum() == (round_t[k][:, int(round(cx))] > 0.5).sum(), k  # across: unchanged
PY
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/long" --steps 2 --batch 2 \
  --eval-every 100 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1 --along-sigma-growth 2 > /dev/null
/usr/bin/python3 -c "import onnx, sys; m = {p.key: p.value for p in onnx.load(sys.argv[1]).metadata_props}; assert float(m['along_sigma_growth_cells']) == 2, m" \
  "$work/long/model.onnx"
# Fine-tuning: a new run from those weights (step 0, a fresh schedule).
/usr/bin/python3 "$here/train_detector.py" --data "$work/data" --out "$work/ft" --init "$work/run/checkpoint.pt" \
  --steps 2 --batch 2 --eval-every 100 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 2 | tee "$work/ft.log"
grep -q "fine-tuning from .* (its step 8)" "$work/ft.log"
test -s "$work/ft/model.onnx"
# An untrained net has low peaks: a low threshold makes points to compare;
# no orientation rule, which PyTorch does not reproduce (parity is of the networks).
# One instrument: the arg-max decoding that parity.py reproduces.
"$lapose" detect --input "$work/data" --detector "$work/run/model.onnx" --refiner none --orient-min-contrast 0 --detector-recheck-jump 0 --out "$work/cpp.csv" \
  --confidence-threshold 0.01 --max-frames 12 --max-instruments 1 --quiet
/usr/bin/python3 "$here/parity.py" --checkpoint "$work/run/checkpoint.pt" --input "$work/data" \
  --cpp "$work/cpp.csv" --threshold 0.01 --tolerance-px 0.1
# A head trainer on that detector (train_offsets.py: points 2-5 from point 1,
# one ONNX with three outputs; train_quarter_head.py: heatmaps and mask at
# /4, on the frozen backbone): trains, resumes, exports, and lapose detect
# places the points as PyTorch does (parity.py reads the head's checkpoint).
head_round_trip() {  # TRAINER OUT_NAME SEED_KEY
  /usr/bin/python3 "$here/$1" --detector "$work/run/model.onnx" --data "$work/data" --out "$work/$2" \
    --cache "$work/run/cache" --steps 3 --batch 2 --eval-every 3 --checkpoint-every 2 --log-every 1 --val-every-seq 2 \
    --val-frames 8 --seed 1
  /usr/bin/python3 "$here/$1" --detector "$work/run/model.onnx" --data "$work/data" --out "$work/$2" \
    --cache "$work/run/cache" --steps 4 --batch 2 --eval-every 100 --log-every 1 --val-every-seq 2 --val-frames 8 \
    --seed 1 | tee "$work/$2.log"
  grep -q "resumed from .* at step 3" "$work/$2.log"
  test -s "$work/$2/model.onnx"
  test -s "$work/$2/curves.png"
  "$lapose" detect --input "$work/data" --detector "$work/$2/model.onnx" --refiner none --orient-min-contrast 0 --detector-recheck-jump 0 \
    --out "$work/cpp_$2.csv" --confidence-threshold 0.01 --max-frames 12 --max-instruments 1 --quiet
  /usr/bin/python3 "$here/parity.py" --checkpoint "$work/$2/checkpoint.pt" --input "$work/data" \
    --cpp "$work/cpp_$2.csv" --threshold 0.01 --tolerance-px 0.1
  # Exported again without --seed: the metadata keeps the run's seed (1), not
  # the trainer's default.
  /usr/bin/python3 "$here/$1" --detector "$work/run/model.onnx" --data "$work/data" --out "$work/$2" \
    --cache "$work/run/cache" --steps 4 --val-every-seq 2 --export-only
  /usr/bin/python3 -c "import onnx, sys; m = {p.key: p.value for p in onnx.load(sys.argv[1]).metadata_props}; \
assert m[sys.argv[2]] == '1', m[sys.argv[2]]" "$work/$2/model.onnx" "$3"
}
head_round_trip train_offsets.py offsets offset_training_seed
head_round_trip train_quarter_head.py quarter head_training_seed
/usr/bin/python3 -c "import onnx, sys; m = {p.key: p.value for p in onnx.load(sys.argv[1]).metadata_props}; assert m['stride'] == '4', m" \
  "$work/quarter/model.onnx"
# The backbone fine-tuned with it, from that checkpoint, points 2-5 learnt
# from the detector's own heatmaps: the backbone's weights must move.
/usr/bin/python3 "$here/train_quarter_head.py" --detector "$work/run/model.onnx" --data "$work/data" --out "$work/quarter-ft" \
  --cache "$work/run/cache" --init "$work/quarter/checkpoint.pt" --backbone-lr-scale 0.5 --distill 2-5 --steps 2 --batch 2 \
  --eval-every 100 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1 | tee "$work/quarter-ft.log"
grep -q "fine-tuning from .*quarter/checkpoint.pt" "$work/quarter-ft.log"
test -s "$work/quarter-ft/model.onnx"
/usr/bin/python3 -c "import sys, torch; a, b = (torch.load(p)['model']['net.stem.0.weight'] for p in sys.argv[1:]); assert not torch.equal(a, b)" \
  "$work/quarter/checkpoint.pt" "$work/quarter-ft/checkpoint.pt"
/usr/bin/python3 "$here/train_refiner.py" --data "$work/data" --out "$work/refiner" --steps 4 --batch 4 \
  --eval-every 2 --checkpoint-every 2 --log-every 1 --val-every-seq 2 --val-frames 8 --seed 1
test -s "$work/refiner/model.onnx"
test -s "$work/refiner/curves.png"
"$lapose" detect --input "$work/data" --detector "$work/run/model.onnx" --refiner "$work/refiner/model.onnx" --orient-min-contrast 0 --detector-recheck-jump 0 \
  --out "$work/cpp_refined.csv" --confidence-threshold 0.01 --max-frames 12 --max-instruments 1 --quiet
/usr/bin/python3 "$here/parity.py" --checkpoint "$work/run/checkpoint.pt" \
  --refiner-checkpoint "$work/refiner/checkpoint.pt" --input "$work/data" --cpp "$work/cpp_refined.csv" \
  --threshold 0.01 --tolerance-px 0.1
/usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --test "$work/data" --out "$work/edge" --steps 4 \
  --batch 16 --strips-per-side 4 --eval-every 2 --checkpoint-every 2 --log-every 1 --val-every-seq 2 --seed 1 --recompress-fraction 0.5 --blur-fraction 0.5 \
  | tee "$work/edge.log"
test -s "$work/edge/model.onnx"
test -s "$work/edge/curves.png"
test -s "$work/edge/validation.json"
grep -q "PyTorch vs OpenCV DNN: max offset difference" "$work/edge.log"
"$lapose" eval --data "$work/data" --edge-refiner "$work/edge/model.onnx" --out "$work/eval-edge" --max-frames 6 \
  > "$work/eval-edge.txt"
test -s "$work/eval-edge/summary.json"
# The paired form (--paired: the opposite side's strip beside each side's
# own): trains, exports with paired = 1, parity holds, the C++ path runs it
# and refines sides with it, and it refuses to resume a single run.
/usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --test "$work/data" --out "$work/edge-paired" \
  --steps 4 --batch 16 --strips-per-side 4 --eval-every 2 --checkpoint-every 2 --log-every 1 --val-every-seq 2 --seed 1 \
  --blur-fraction 0.5 --paired | tee "$work/edge-paired.log"
grep -q "PyTorch vs OpenCV DNN: max offset difference" "$work/edge-paired.log"
/usr/bin/python3 - "$work/edge-paired/model.onnx" "$here" <<'PY'
import sys
sys.path.insert(0, sys.argv[2])
import lapose_edge_refiner as le
assert le.onnx_is_paired(sys.argv[1]), "a --paired model's metadata must say paired = 1"
PY
if /usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --out "$work/edge-paired" --steps 6 \
  --strips-per-side 4 > "$work/edge-paired-resume.txt" 2>&1; then
  echo "resuming a --paired run without --paired must fail" >&2; exit 1
fi
grep -q "trained with --paired" "$work/edge-paired-resume.txt"
# A run's network width is its own: resuming with another --width is refused
# (the checkpoint's tensors would not fit), an export takes the run's.
if /usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --out "$work/edge" --steps 6 \
  --strips-per-side 4 --width 2 > "$work/edge-width-resume.txt" 2>&1; then
  echo "resuming a --width 1 run with --width 2 must fail" >&2; exit 1
fi
grep -q "trained with --width 1" "$work/edge-width-resume.txt"
# --channels-last (measured, not in the recipe): trains and exports with
# parity, and a run is resumed only in the memory format it began in.
/usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --out "$work/edge-cl" --steps 4 --batch 16 \
  --strips-per-side 4 --eval-every 2 --checkpoint-every 2 --log-every 1 --val-every-seq 2 --seed 1 --channels-last \
  | tee "$work/edge-cl.log"
grep -q "PyTorch vs OpenCV DNN: max offset difference" "$work/edge-cl.log"
if /usr/bin/python3 "$here/train_edge_refiner.py" --data "$work/data" --out "$work/edge-cl" --steps 6 \
  --strips-per-side 4 > "$work/edge-cl-resume.txt" 2>&1; then
  echo "resuming a --channels-last run without the flag must fail" >&2; exit 1
fi
grep -q "trained with --channels-last" "$work/edge-cl-resume.txt"
"$lapose" eval --data "$work/data" --edge-refiner "$work/edge-paired/model.onnx" --out "$work/eval-edge-paired" \
  --max-frames 6 > "$work/eval-edge-paired.txt"
/usr/bin/python3 - "$work/eval-edge-paired/summary.json" <<'PY'
import json, sys
e = json.load(open(sys.argv[1]))["edge_refiner"]
assert e["model"].endswith("edge-paired/model.onnx") and e["sides_of_pairs"] > 0 and e["sides_moved"] > 0, e
PY
/usr/bin/python3 "$here/edge_refiner_lean.py" --data "$work/data" --model "$work/edge-paired/model.onnx" --per-side 2 \
  --out "$work/lean/lean-paired.json" > /dev/null
# The edge refiner's signed error across the true silhouette (its lean), with
# the smoke model: strips cut, every one scored, the bins add up.
/usr/bin/python3 "$here/edge_refiner_lean.py" --data "$work/data" --model "$work/edge/model.onnx" --per-side 2 \
  --out "$work/lean/lean.json" > "$work/lean.txt"
/usr/bin/python3 - "$work/lean/lean.json" <<'PY'
import json, math, sys
r = json.load(open(sys.argv[1]))
n = r["all"]["n"]
assert n > 0 and math.isfinite(r["all"]["mean_px"]), r["all"]
for table in ("by_outside_grey", "by_contrast_in_minus_out"):
    assert sum(v["n"] for v in r[table].values()) == n, (table, r[table])
PY
# The lean by the light's angle at the limb: every strip in one side class
# and one angle bin; and the angle itself: 0 on every limb with the light
# at the camera centre, + on the limb that faces a light beside it.
/usr/bin/python3 "$here/edge_refiner_lean_by_light.py" --data "$work/data" --model "$work/edge/model.onnx" \
  --frames 12 --per-side 2 --out "$work/lean/lean-light.json" > /dev/null
/usr/bin/python3 - "$work/lean/lean-light.json" "$here" <<'PY'
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[2])
import lapose_edge_refiner as le
r = json.load(open(sys.argv[1]))
n = r["all"]["n"]
assert n > 0, r["all"]
assert sum(v["all"]["n"] for v in r["by_side"].values()) == n, r["by_side"]
assert sum(v["n"] for v in r["by_alpha_deg"].values()) == n, r["by_alpha_deg"]
s = np.arange(0.0, 50.0, 5.0)
limbs = le.limb_points(np.array([3.0, -2.0, 100.0]), np.array([0.3, 0.9, 0.4]), 2.5, s)
for a in le.limb_light_angles_deg(limbs, 2.5, [0, 0, 0]):
    assert np.abs(a).max() < 1e-9, a
limbs = le.limb_points(np.array([0.0, 0.0, 100.0]), np.array([0.0, 1.0, 0.0]), 2.5, s)
left, right = le.limb_light_angles_deg(limbs, 2.5, [5, 0, 0])
l_limb, r_limb, _ = limbs
facing, away = (right, left) if r_limb[0, 0] > l_limb[0, 0] else (left, right)
assert (facing > 2.5).all() and (away < -2.5).all(), (facing, away)
PY
# train/upscale_dataset.py (the small-frame training sets) against the C++
# working resolution: the 480x270 set evaluated upscaled by lapose eval
# itself, and its copy upscaled on disk evaluated as it is, must agree
# (only the copy's JPEG re-encoding differs).
/usr/bin/python3 "$here/upscale_dataset.py" "$work/data" "$work/data-up" --width 1280 > /dev/null 2>&1
"$lapose" eval --data "$work/data" --out "$work/eval-small" > /dev/null
"$lapose" eval --data "$work/data-up" --min-working-width 0 --out "$work/eval-up" > /dev/null
/usr/bin/python3 - "$work" <<'PY'
import csv, json, statistics, sys
w = sys.argv[1]
a = json.load(open(f"{w}/eval-small/summary.json"))
b = json.load(open(f"{w}/eval-up/summary.json"))
assert a["working_resolution"][0]["working"] == b["working_resolution"][0]["input"] == [1280, 720], \
    (a["working_resolution"], b["working_resolution"])
assert a["frames_with_pose"] == b["frames_with_pose"] > 0, (a["frames_with_pose"], b["frames_with_pose"])
# Frame by frame (paired), every frame of the set (48 views): the medians of
# two 12-frame runs differ by the copy's JPEG noise alone by up to 0.3 mm;
# paired differences do not. A wrong scale moves every pair's length (1 %:
# 3 px), a shifted grid the two sides' signed errors in opposite directions
# (their half difference), a blurred or sharpened copy both alike (their
# mean).
ra = list(csv.DictReader(open(f"{w}/eval-small/per_frame.csv")))
rb = list(csv.DictReader(open(f"{w}/eval-up/per_frame.csv")))
def paired(col):
    return [float(x[col]) - float(y[col]) for x, y in zip(ra, rb) if x[col] and y[col]]
dl, dz = paired("pair_length_px"), paired("err_z_mm")
left, right = paired("left_edge_err_px"), paired("right_edge_err_px")
shift = statistics.median([(x - y) / 2 for x, y in zip(left, right)])
width = statistics.median([(x + y) / 2 for x, y in zip(left, right)])
print(f"upscaled in C++ vs on disk, per frame: pair length max |d| {max(map(abs, dl)):.3f} px, "
      f"sides' shift d {shift:+.3f} px, width d {width:+.3f} px, depth error median d {statistics.median(dz):+.3f} mm")
# Measured: 0.28 px, +0.03 px, -0.01 px, +0.01 mm; the copy shifted by 1 px
# (at 1280): shift +0.65 px.
assert len(dl) == a["frames_with_pose"] and max(map(abs, dl)) < 0.5, dl
assert abs(shift) < 0.25 and abs(width) < 0.25, (shift, width)
assert abs(statistics.median(dz)) < 0.15, dz
PY
# The paired-strip experiment (train/paired_edge_refiner_experiment.py):
# both modes train on the same cut strips and report the per-sequence lean.
for mode in paired single; do
  /usr/bin/python3 "$here/paired_edge_refiner_experiment.py" --mode "$mode" --data "$work/data" --test "$work/data" \
    --cache "$work/pair-cache" --out "$work/pair-$mode" --steps 3 --batch 8 --per-frame 2 --val-every-seq 2 > /dev/null
  /usr/bin/python3 -c "import json, math, sys; r = json.load(open(sys.argv[1])); t = list(r['tests'].values())[0]; \
assert r['mode'] == sys.argv[2] and t['strips'] > 0 and math.isfinite(t['sequence_lean_rms_px']), r" "$work/pair-$mode.json" "$mode"
done
# Point 5's error split into each sequence's depth bias and the rest
# (train/depth_bias_by_sequence.py) on that evaluation: it reads the set's
# scopes and the evaluation's rows, and the oracle range takes the error
# down to what the axis leaves.
/usr/bin/python3 "$here/depth_bias_by_sequence.py" --data "$work/data" --eval "$work/eval-small" --point 3 | tee "$work/bias.txt"
grep -q "^point 3 mean error: .* px as evaluated" "$work/bias.txt"
# The recipe's choice among seeds (train/select_detector.py): two candidates
# scored through lapose eval, a third left out by the guard's mark; the
# choice is the lower capped mean tip error; with none scorable it exits 1.
cp -r "$work/ft" "$work/guarded"
echo "validation detection 0.0 % is under --min-val-detection 30 %" > "$work/guarded/guard_failed"
/usr/bin/python3 "$here/select_detector.py" --data "$work/data" --refiner "$work/refiner/model.onnx" \
  --edge-refiner "$work/edge/model.onnx" --candidate "$work/run" --candidate "$work/ft" --candidate "$work/guarded" \
  --out "$work/select" --lapose "$lapose" > "$work/select.log"
/usr/bin/python3 - "$work/select/selection.json" <<'PY'
import json, math, sys
s = json.load(open(sys.argv[1]))
c = s["candidates"]
assert "guard" in c["guarded"]["not_scored"], c["guarded"]
scores = {k: c[k]["capped_mean_tip_error_mm"] for k in ("run", "ft")}
assert all(math.isfinite(v) and 0 <= v <= s["cap_mm"] for v in scores.values()), scores
best = min(scores, key=scores.get)
assert s["chosen"] == c[best]["model"] and s["chosen_run"].endswith(best), (s["chosen"], scores)
PY
rc=0
/usr/bin/python3 "$here/select_detector.py" --data "$work/data" --refiner "$work/refiner/model.onnx" \
  --edge-refiner "$work/edge/model.onnx" --candidate "$work/guarded" --out "$work/select-none" --lapose "$lapose" \
  > "$work/select-none.log" 2>&1 || rc=$?
test "$rc" -eq 1
grep -q "no candidate could be scored" "$work/select-none.log"
echo "smoke test passed"
