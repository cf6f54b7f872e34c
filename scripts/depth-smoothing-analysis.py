#!/usr/bin/python3
"""What a short zero-phase depth smoother would do to an evaluation's poses.

An analysis, not a feature: reads `lapose eval`'s DIR/per_frame.csv and the
dataset's ground_truth.csv, replaces each pose's depth along its camera ray
(its distance from the camera centre; the image position stays) by a
weighted mean over the frame and its neighbours of the same sequence, and
prints the mean X / Y / Z errors before and after. The lead it measures is in
models/README.md ("Not good enough yet").

  scripts/depth-smoothing-analysis.py DATASET EVAL_DIR [--weights 1,1,1]
  scripts/depth-smoothing-analysis.py data/detector-test results/rep-whole/detector-test
"""
import argparse
import csv
import os
import sys

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dataset")
    ap.add_argument("eval_dir")
    ap.add_argument("--weights", default="1,1,1", help="odd number of weights centred on the frame")
    a = ap.parse_args()
    w = np.array([float(x) for x in a.weights.split(",")])
    if len(w) % 2 != 1 or (w < 0).any() or w.sum() <= 0:
        sys.exit("--weights: give an odd number of non-negative weights, e.g. 1,1,1 or 1,2,1")
    half = len(w) // 2
    gt_path = os.path.join(a.dataset, "ground_truth.csv")
    pf_path = os.path.join(a.eval_dir, "per_frame.csv")
    for p in (gt_path, pf_path):
        if not os.path.exists(p):
            sys.exit(f"{p}: not found (run lapose generate / lapose eval first)")
    gt = {(r["frame"], r["camera"]): r for r in csv.DictReader(open(gt_path))}
    rows = list(csv.DictReader(open(pf_path)))
    try:
        seq = np.array([int(gt[(r["frame"], r["camera"])]["sequence"]) for r in rows])
    except KeyError as e:
        sys.exit(f"{pf_path}: frame {e} is not in {gt_path}: is this the evaluation of that dataset?")
    cam = np.array([int(r["camera"]) for r in rows])
    ok = np.array([r["status"] == "ok" for r in rows])
    truth = np.array([[float(r[k]) for k in ("gt_x_mm", "gt_y_mm", "gt_z_mm")] for r in rows])
    est = np.array([[float(r[k]) if r[k] else np.nan for k in ("est_x_mm", "est_y_mm", "est_z_mm")] for r in rows])
    dist = np.linalg.norm(est, axis=1)
    smooth = est.copy()
    n = len(rows)
    for i in range(n):
        if not ok[i]:
            continue
        idx = [j for j in range(i - half, i + half + 1)
               if 0 <= j < n and ok[j] and seq[j] == seq[i] and cam[j] == cam[i]]
        if len(idx) < len(w):
            continue  # a sequence's ends and gaps keep their own depth
        smooth[i] = est[i] * (np.dot(w, dist[idx]) / w.sum()) / dist[i]
    before = np.abs(est[ok] - truth[ok]).mean(0)
    after = np.abs(smooth[ok] - truth[ok]).mean(0)
    print(f"{pf_path}: {ok.sum()} poses, weights {a.weights}")
    print("  mean |error| X / Y / Z (mm) as evaluated: %.3f / %.3f / %.3f" % tuple(before))
    print("  with the depth smoothed:                 %.3f / %.3f / %.3f" % tuple(after))


if __name__ == "__main__":
    main()
