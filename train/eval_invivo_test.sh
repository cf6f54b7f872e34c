#!/usr/bin/env bash
# train/eval_invivo.py on frames whose answers are known: generated 1080p
# frames, written out as an image folder with an annotations.xml in the
# real set's format (head point = the true tip, direction = the true shaft
# direction tip -> handle, both in the image), tracked with lapose track
# --jsonl and scored with --track; then the same annotations with every
# direction turned by 180 degrees, which the scorer must call reversed; then
# with every head point moved 300 px away (7.5 head sizes), which it must
# count as answers far from the annotated tools.
# Usage: train/eval_invivo_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: eval_invivo_test.sh PATH/TO/lapose}
here=$(cd "$(dirname "$0")" && pwd)
work=$(mktemp -d /tmp/lapose-invivo-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$lapose" generate --out "$work/data" --frames 24 --sequence-frames 24 --seed 17 --quiet
/usr/bin/python3 - "$work" <<'PY'
import csv, math, os, shutil, sys
work = sys.argv[1]
os.makedirs(f"{work}/set/frames")
for turn, shift, name in ((0.0, 0, "annotations.xml"), (math.pi, 0, "reversed.xml"), (0.0, 300, "far.xml")):
    out = ["<annotations>"]
    for r in csv.DictReader(open(f"{work}/data/ground_truth.csv")):
        if r["camera"] != "0":
            continue  # the folder holds one scope's frames
        idx = 1000 + int(r["frame"])
        if name == "annotations.xml":
            shutil.copy(f"{work}/data/{r['image']}", f"{work}/set/frames/{idx:06d}.jpg")
        if r["p1_present"] != "1" or r["p2_present"] != "1":
            continue
        u1, v1, u2, v2 = (float(r[k]) for k in ("p1_u", "p1_v", "p2_u", "p2_v"))
        a = (math.atan2(v2 - v1, u2 - u1) + turn) % (2 * math.pi)
        u = u1 + shift if u1 + shift < 1900 else u1 - shift
        out.append(f"<frame><PositionIndex>{idx}</PositionIndex><tool>{v1} {u} 40 {a}</tool></frame>")
    out.append("</annotations>")
    open(f"{work}/set/{name}", "w").write("\n".join(out))
PY
"$lapose" track --input "$work/set/frames" --camera "$work/data/cameras/cam0.yaml" --mode offline \
  --jsonl "$work/track.jsonl" --quiet
for ann in annotations reversed far; do
  /usr/bin/python3 "$here/eval_invivo.py" --annotations "$work/set/$ann.xml" --track "$work/track.jsonl" \
    --camera "$work/data/cameras/cam0.yaml" --out "$work/$ann" > /dev/null
done
/usr/bin/python3 - "$work" <<'PY'
import json, sys
work = sys.argv[1]
s = json.load(open(f"{work}/annotations/invivo.json"))["summary"]
r = json.load(open(f"{work}/reversed/invivo.json"))["summary"]
f = json.load(open(f"{work}/far/invivo.json"))["summary"]
p, m = s["pipeline"], s["module1"]
print(f"pipeline: pose {p['rate']:.2f}, tip {p['tip_distance_px']['median']:.2f} px, "
      f"angle {p['angle_error_deg']['median']:.2f} deg, off line {p['head_off_line_px']['median']:.2f} px; "
      f"module 1: detected {m['rate']:.2f}, point 1 {m['tip_distance_px']['median']:.2f} px")
assert p["frames_with_tool"] >= 20, p
assert p["rate"] >= 0.9 and m["rate"] >= 0.9, (p["rate"], m["rate"])
# The pose's tip projected is the true tip to a few px, its axis the true
# direction to a degree (generated frames: 0.3 px, 0.3 deg typical).
assert p["tip_distance_px"]["median"] < 3.0, p["tip_distance_px"]
assert p["angle_error_deg"]["median"] < 1.5 and p["angle_within_15deg"] >= 0.95, p["angle_error_deg"]
assert p["head_off_line_px"]["median"] < 2.0, p["head_off_line_px"]
assert m["tip_distance_px"]["median"] < 5.0, m["tip_distance_px"]
assert r["pipeline"]["angle_reversed_over_165deg"] >= 0.95, r["pipeline"]
assert r["module1"]["angle_reversed_over_165deg"] >= 0.95, r["module1"]
# Every answer on the annotated tool: none far, the near-only score the same.
assert p["answers_far_from_annotated_tools"] == 0, p
assert p["angle_within_15deg_near_annotated_tools"] == p["angle_within_15deg"], p
# Head points 7.5 head sizes off: every answer counted far, none scored near.
fp = f["pipeline"]
assert fp["answers_far_from_annotated_tools"] == fp["angle_error_deg"]["n"] > 0, fp
assert fp["angle_within_15deg_near_annotated_tools"] == 0.0, fp
print("ok")
PY
