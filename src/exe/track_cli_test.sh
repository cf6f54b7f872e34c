#!/usr/bin/env bash
# lapose track's recording flags end to end, through the CLI, on a small
# generated dataset: --two-pass and --smooth-depth-s give, frame by frame,
# the poses lapose eval scores with --incision-whole-run --smooth-depth-s
# (the tracker and the evaluation share the code), their summary says what
# was done, and misuse is refused with exit code 2 and a message saying what
# to do (lapose eval's too: flags its point source would not read); an
# --edge-refiner given alone turns the small-frame edge refiner off.
# Usage: track_cli_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: track_cli_test.sh PATH/TO/lapose}
work=$(mktemp -d /tmp/lapose-track-cli-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$lapose" generate --out "$work/data" --frames 60 --width 960 --height 540 --sequence-frames 30 --seed 5 --quiet
"$lapose" track --input "$work/data" --two-pass --smooth-depth-s 0.2 --csv "$work/poses.csv" \
  --summary "$work/summary.json" --quiet
"$lapose" eval --data "$work/data" --camera 0 --detector model --incision-whole-run --smooth-depth-s 0.2 \
  --out "$work/eval" > /dev/null 2>&1
/usr/bin/python3 - "$work" <<'PY'
import csv, json, sys
work = sys.argv[1]
s = json.load(open(f"{work}/summary.json"))
assert s["frames_processed"] == 60, s["frames_processed"]
assert s["incision"]["from_earlier_pass"] is True and s["incision"]["stretches"] == 1, s["incision"]
assert s["incision"]["frames_with_prior"] >= 55, s["incision"]
d = s["depth_smoothing"]
assert d["half_window_s"] == 0.2 and d["frames_smoothed"] >= 40, d
track = {int(r["input_index"]): r for r in csv.DictReader(open(f"{work}/poses.csv")) if r["status"] == "ok"}
ev = {int(r["frame"]): r for r in csv.DictReader(open(f"{work}/eval/per_frame.csv")) if r["status"] == "ok"}
both = sorted(set(track) & set(ev))
assert len(both) >= 55, f"only {len(both)} frames with a pose in both"
worst = max(abs(float(track[f][f"tip_{c}_mm"]) - float(ev[f][f"est_{c}_mm"])) for f in both for c in "xyz")
print(f"{len(both)} frames: track and eval tips agree to {worst:.2g} mm; {d['frames_smoothed']} smoothed")
assert worst < 1e-3, worst
PY
# Misuse: refused before any frame is read, with exit code 2 and the fix in the message.
expect_refusal() {
  local what=$1
  shift
  set +e
  "$lapose" track "$@" --csv "$work/x.csv" 2> "$work/err.txt"
  local rc=$?
  set -e
  if [ "$rc" -ne 2 ] || ! grep -q -- "$what" "$work/err.txt"; then
    echo "expected exit 2 and '$what' for: lapose track $*; got $rc:"; cat "$work/err.txt"; exit 1
  fi
}
expect_refusal "use --mode offline" --input "$work/data" --two-pass --mode live
expect_refusal "must be in \[0, 5\] s" --input "$work/data" --smooth-depth-s -1
# lapose eval: a flag the chosen point source never reads is refused, not ignored.
expect_eval_refusal() {
  local what=$1
  shift
  set +e
  "$lapose" eval --data "$work/data" --out "$work/eval-refused" --quiet "$@" > /dev/null 2> "$work/err.txt"
  local rc=$?
  set -e
  if [ "$rc" -ne 2 ] || ! grep -q -- "$what" "$work/err.txt" || [ -e "$work/eval-refused/summary.json" ]; then
    echo "expected exit 2, '$what' and no summary for: lapose eval $*; got $rc:"; cat "$work/err.txt"; exit 1
  fi
}
expect_eval_refusal "--refiner-views, --detector-threads set the learned detector, but --detector is oracle" \
  --refiner-views 8 --detector-threads 1
expect_eval_refusal "give --detector model or PATH.onnx" --detector oracle --detector-input 384 224
expect_eval_refusal "--oracle-noise-px, --seed set the oracle's points, but --detector is model" \
  --detector model --oracle-noise-px 1 --seed 3
# The small-frame edge refiner: an --edge-refiner PATH.onnx given alone
# applies to every frame; given with --edge-refiner-small, both are kept.
small_model() {
  "$lapose" track --print-config json "$@" |
    /usr/bin/python3 -c 'import json, sys; e = json.load(sys.stdin)["edge_refiner"]; print(e["model"], e["small_frame_model"])'
}
[ "$(small_model)" = "model model" ] || { echo "default edge refiners: $(small_model)" >&2; exit 1; }
[ "$(small_model --edge-refiner mine.onnx)" = "mine.onnx none" ] ||
  { echo "--edge-refiner alone: $(small_model --edge-refiner mine.onnx)" >&2; exit 1; }
[ "$(small_model --edge-refiner mine.onnx --edge-refiner-small small.onnx)" = "mine.onnx small.onnx" ] ||
  { echo "--edge-refiner with --edge-refiner-small: not both kept" >&2; exit 1; }
[ "$(small_model --edge-refiner model)" = "model model" ] || { echo "--edge-refiner model turned the small one off" >&2; exit 1; }
echo "track CLI: recording flags OK"
