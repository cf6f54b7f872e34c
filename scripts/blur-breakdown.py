#!/usr/bin/python3
"""Pose errors of one `lapose eval` run by how much the shaft was smeared
across its sides during the exposure (motion blur).

  scripts/blur-breakdown.py --data data/detector-test-fast --run results/fast [--exposure-s 0.0167]

The smear is the tip's image speed across the shaft (from the neighbouring
ground-truth frames of the same sequence and camera, central difference)
times the exposure (the generator's default 1/60 s, RenderOptions in
src/lapose/synth/renderer.h). It is an estimate: the renderer smears the
tool by the tip's own image motion over the exposure, and a central
difference over two frames underestimates sharp turns. Frames at a
sequence's ends, or without points 1 and 2 in the image, are left out.
"""
import argparse
import csv
import os
import statistics
import sys

import numpy as np

BINS_PX = [0, 4, 8, 12, 1e9]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the lapose dataset the run evaluated")
    ap.add_argument("--run", required=True, help="the lapose eval output folder (its per_frame.csv)")
    ap.add_argument("--exposure-s", type=float, default=1.0 / 60.0, help="exposure time (s)")
    args = ap.parse_args()
    gt_path = os.path.join(args.data, "ground_truth.csv")
    pf_path = os.path.join(args.run, "per_frame.csv")
    for p in (gt_path, pf_path):
        if not os.path.isfile(p):
            sys.exit(f"{p}: not found (--data is a dataset folder, --run a lapose eval --out folder)")
    with open(gt_path) as f:
        gt = {(r["frame"], r["camera"]): r for r in csv.DictReader(f)}
    with open(pf_path) as f:
        runs = list(csv.DictReader(f))

    def uv(r):
        return np.array([float(r["p1_u"]), float(r["p1_v"])])

    rows = {i: [] for i in range(len(BINS_PX) - 1)}
    for x in runs:
        key = (x["frame"], x["camera"])
        g, a, b = gt.get(key), gt.get((str(int(x["frame"]) - 1), x["camera"])), gt.get((str(int(x["frame"]) + 1), x["camera"]))
        if not g or not a or not b or not (a["sequence"] == g["sequence"] == b["sequence"]):
            continue
        if g["p1_present"] != "1" or g["p2_present"] != "1" or a["p1_present"] != "1" or b["p1_present"] != "1":
            continue
        dt = float(b["time_s"]) - float(a["time_s"])
        if dt <= 0:
            continue
        along = np.array([float(g["p2_u"]), float(g["p2_v"])]) - uv(g)
        if np.linalg.norm(along) == 0:
            continue
        along /= np.linalg.norm(along)
        across = np.array([-along[1], along[0]])
        smear_px = abs((uv(b) - uv(a)) @ across) / dt * args.exposure_s
        k = next(i for i in range(len(BINS_PX) - 1) if smear_px < BINS_PX[i + 1])
        rows[k].append(x)

    print(f"{'smear across (px)':>18} {'frames':>7} {'pose %':>7} {'|Z| mean mm':>12} {'orient mean deg':>16} "
          f"{'width err median px':>20}")
    for k, xs in rows.items():
        if not xs:
            continue
        ok = [x for x in xs if x["status"] == "ok"]
        z = [abs(float(x["err_z_mm"])) for x in ok]
        o = [float(x["orientation_err_deg"]) for x in ok]
        w = [float(x["width_err_tip_px"]) for x in ok if x["width_err_tip_px"] != ""]
        hi = BINS_PX[k + 1]
        label = f"{BINS_PX[k]:.0f}-{hi:.0f}" if hi < 1e8 else f">= {BINS_PX[k]:.0f}"
        print(f"{label:>18} {len(xs):>7} {100.0 * len(ok) / len(xs):>7.1f} "
              f"{statistics.mean(z) if z else float('nan'):>12.3f} {statistics.mean(o) if o else float('nan'):>16.3f} "
              f"{statistics.median(w) if w else float('nan'):>+20.2f}")


if __name__ == "__main__":
    main()
