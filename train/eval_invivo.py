#!/usr/bin/python3
"""Scores `lapose detect` on real in-vivo frames with 2D labels (the
Sznitman et al. MICCAI 2012 laparoscopy frames; measuring only, never
training, never copied into the repository):

  ./build/lapose detect --input ../shared/data/real-invivo-laparoscopy-2012/frames --out invivo.csv
  /usr/bin/python3 train/eval_invivo.py --annotations ../shared/data/real-invivo-laparoscopy-2012/annotations.xml \
      --detections invivo.csv --out results/invivo

Per frame with an annotated instrument: detected (>= 2 of the 5 points),
distance of point 1 to the annotated head point (px; the annotation marks a
point on the metallic head near where the jaws meet the shaft, so a few px
of offset are expected), and the angle between the detected shaft direction
(point 1 toward the farthest detected point) and the annotated one.
With two instruments annotated, point 1 is matched to the nearer one.
Writes OUT/invivo.json and prints a summary.
"""
import argparse
import csv
import json
import math
import os
import re

import numpy as np


def read_annotations(path):
    text = open(path).read()
    frames = {}
    for m in re.finditer(r"<frame>(.*?)</frame>", text, re.S):
        body = m.group(1)
        idx = int(re.search(r"<PositionIndex>\s*(\d+)\s*</PositionIndex>", body).group(1))
        tools = []
        for t in re.finditer(r"<tool>\s*([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s*</tool>", body):
            row, col, scale, ang = (float(v) for v in t.groups())
            tools.append(dict(x=col, y=row, scale=scale, angle=ang))
        frames[idx] = tools
    return frames


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--annotations", required=True)
    ap.add_argument("--detections", required=True, help="CSV written by lapose detect on the frames folder")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    ann = read_annotations(args.annotations)
    if not ann:
        raise SystemExit(f"{args.annotations}: no <frame> entries")
    with open(args.detections) as f:
        rows = list(csv.DictReader(f))
    frames_with_tool = detected = 0
    dist, dist_rel, angle = [], [], []
    per_frame = []
    for r in rows:
        idx = int(os.path.splitext(os.path.basename(r["image"]))[0])
        tools = ann.get(idx, [])
        if not tools:
            continue
        frames_with_tool += 1
        pts = [(float(r[f"p{k}_u"]), float(r[f"p{k}_v"])) for k in range(1, 6) if float(r[f"p{k}_conf"]) > 0]
        present = [float(r[f"p{k}_conf"]) > 0 for k in range(1, 6)]
        ok = sum(present) >= 2
        detected += ok
        rec = dict(frame=idx, detected=bool(ok))
        if present[0]:
            p1 = (float(r["p1_u"]), float(r["p1_v"]))
            t = min(tools, key=lambda t: math.hypot(t["x"] - p1[0], t["y"] - p1[1]))
            d = math.hypot(t["x"] - p1[0], t["y"] - p1[1])
            dist.append(d)
            dist_rel.append(d / t["scale"] if t["scale"] > 0 else float("nan"))
            rec["p1_distance_px"] = d
            if ok:
                far = max(pts, key=lambda p: math.hypot(p[0] - p1[0], p[1] - p1[1]))
                a = math.atan2(far[1] - p1[1], far[0] - p1[0])
                diff = abs((a - t["angle"] + math.pi) % (2 * math.pi) - math.pi)
                angle.append(math.degrees(diff))
                rec["angle_error_deg"] = math.degrees(diff)
        per_frame.append(rec)

    def stats(v):
        v = np.array([x for x in v if x == x])
        if v.size == 0:
            return dict(n=0)
        return dict(n=int(v.size), mean=float(v.mean()), median=float(np.median(v)), p90=float(np.percentile(v, 90)))

    rep = dict(frames=len(rows), frames_with_tool=frames_with_tool,
               detection_rate=detected / max(1, frames_with_tool),
               p1_distance_px=stats(dist), p1_distance_over_head_scale=stats(dist_rel),
               angle_error_deg=stats(angle),
               within_20px=float(np.mean(np.array(dist) < 20)) if dist else 0.0,
               angle_within_15deg=float(np.mean(np.array(angle) < 15)) if angle else 0.0,
               # The shaft found but its points ordered the wrong way (tip
               # and handle swapped): the failure a prior on which end is
               # the tip would fix, unlike a miss.
               angle_reversed_over_165deg=float(np.mean(np.array(angle) > 165)) if angle else 0.0,
               source="Sznitman et al., MICCAI 2012 (annotated laparoscopy frames, 384x288)")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "invivo.json"), "w") as f:
        json.dump(dict(summary=rep, per_frame=per_frame), f, indent=2)
    print(json.dumps(rep, indent=2))


if __name__ == "__main__":
    main()
