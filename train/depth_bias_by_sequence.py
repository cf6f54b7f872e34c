#!/usr/bin/python3
"""How much of point 5's error (the pose's axis point 40 mm up the shaft,
projected) is each sequence's own depth bias?

  /usr/bin/python3 train/depth_bias_by_sequence.py --data data/detector-test --eval results/detector-test

Reads a dataset (its ground truth and scope) and `lapose eval`'s
per_frame.csv for it, and prints, per sequence, the median range error of
the posed frames (estimated / true distance of the tip from the camera − 1,
in %), then point 5's mean error three ways: as evaluated; with each
sequence's median range error taken out of its poses (the tip moved along
its camera ray; an oracle correction, for analysis only); and with the true
range (the axis as estimated). Why: point 5 misses its 1.5 px target by the
depth alone (models/README.md, "Not good enough yet"), and this tells a
per-scene bias from frame-to-frame noise.
"""
import argparse
import collections
import csv
import json
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from train_edge_refiner import read_camera  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the dataset lapose eval ran on (one scope)")
    ap.add_argument("--eval", required=True, help="lapose eval's output folder for it (per_frame.csv)")
    ap.add_argument("--point", type=int, default=5, help="which point (2-5) to score")
    a = ap.parse_args()
    gt_path, pf_path = os.path.join(a.data, "ground_truth.csv"), os.path.join(a.eval, "per_frame.csv")
    for p in (gt_path, pf_path, os.path.join(a.data, "manifest.json")):
        if not os.path.isfile(p):
            raise SystemExit(f"depth_bias_by_sequence: no {p}")
    gt = {(r["frame"], r["camera"]): r for r in csv.DictReader(open(gt_path))}
    with open(os.path.join(a.data, "manifest.json")) as f:
        manifest = json.load(f)
    spacing = float(manifest.get("point_spacing_mm", 10.0))  # mm between points (conventions.md)
    cams = [read_camera(os.path.join(a.data, c)) for c in manifest["cameras"]]
    recs, seq = [], collections.defaultdict(list)
    for r in csv.DictReader(open(pf_path)):
        if r["status"] != "ok" or r["gt_x_mm"] == "":
            continue
        g = gt[(r["frame"], r["camera"])]
        cam = r["camera"]
        tip = np.array([float(r[f"est_{c}_mm"]) for c in "xyz"])
        axis = np.array([float(r[f"est_axis_{c}"]) for c in "xyz"])
        tip_true = np.array([float(r[f"gt_{c}_mm"]) for c in "xyz"])
        e = np.linalg.norm(tip) / np.linalg.norm(tip_true) - 1
        key = (cam, g["sequence"])
        seq[key].append(e)
        recs.append((g, key, cams[int(cam)], tip, axis, e))
    if not recs:
        raise SystemExit("depth_bias_by_sequence: no posed frames with a tool in " + pf_path)
    med = {k: float(np.median(v)) for k, v in seq.items()}
    k = a.point
    dist = lambda K, D, P: cv2.projectPoints(P.reshape(1, 3), np.zeros(3), np.zeros(3), K, D)[0][0, 0]
    errs = [[], [], []]
    for g, key, (K, D), tip, axis, e in recs:
        if g[f"p{k}_present"] != "1":
            continue
        truth = np.array([float(g[f"p{k}_u"]), float(g[f"p{k}_v"])])
        along = (k - 1) * spacing * axis
        for i, t in enumerate((tip, tip / (1 + med[key]), tip / (1 + e))):
            errs[i].append(np.linalg.norm(dist(K, D, t + along) - truth))
    print(f"{a.eval}: {len(recs)} posed frames, {len(seq)} sequences")
    if not errs[0]:
        raise SystemExit(f"depth_bias_by_sequence: point {k} is in none of the posed frames")
    for key in sorted(seq, key=lambda s: (int(s[0]), int(s[1]))):
        print(f"  scope {key[0]} sequence {key[1]:>3}: {len(seq[key]):3d} poses, median range error {100 * med[key]:+.3f} %")
    print(f"point {k} mean error: {np.mean(errs[0]):.2f} px as evaluated, {np.mean(errs[1]):.2f} px with each "
          f"sequence's median range error taken out, {np.mean(errs[2]):.2f} px at the true range ({len(errs[0])} frames)")


if __name__ == "__main__":
    main()
