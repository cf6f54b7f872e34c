#!/usr/bin/python3
"""The edge refiner's lean (signed error across the true silhouette, + into
the shaft) by where each side's limb stands to the scope's light.

  /usr/bin/python3 train/edge_refiner_lean_by_light.py --data data/detector-test --out results/lean-light.json
  /usr/bin/python3 train/edge_refiner_lean_by_light.py --data data/benchmark --frames 300 \\
      --model runs/edge-refiner/model.onnx --out results/lean-light-bench.json

For each side of each strip, alpha is the light's angle at the limb: asin of
the limb's outward surface normal dotted with the unit direction to the
light (lapose_edge_refiner.limb_light_angles_deg), from the generator's
truth and the light of the frame's sequence (the manifest's `lights` when
the set jitters it, else render.light_offset_mm). + the limb faces the
light, - it is turned away into its own shade.

Strips are cut across the true silhouette as for training
(train_edge_refiner.cut_side_strip), displaced up to --max-displacement-px,
--per-side of them on each side of --frames frames spread over the set,
and run through the ONNX model with OpenCV DNN (single-strip models only).
Printed and written as JSON: the lean of the sides turned away (alpha <
-0.5 deg), facing the light (> 0.5) and edge-on (|alpha| <= 0.5), each
also where the surround just outside is dark (grey under 40, where a dark
shaft's limb is ambiguous), and by alpha bin with the bin's median
distance to the limb.

Why: on every test set the side turned away from the light leans inward
and the lit side does not, which narrows the pair and puts the tip too far
(models/README.md, "Not good enough yet").
"""
import csv
import json
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import edge_refiner_lean as lean  # noqa: E402
import lapose_edge_refiner as le  # noqa: E402
import train_edge_refiner as te  # noqa: E402

ALPHA_BINS_DEG = [(-90, -4), (-4, -3), (-3, -2), (-2, -1), (-1, 0), (0, 1), (1, 2), (2, 3), (3, 4), (4, 90)]
DARK_OUTSIDE = 40  # grey levels just outside the silhouette


def summary(err, mask, dist=None):
    if not mask.any():
        return dict(n=0)
    out = dict(n=int(mask.sum()), mean_px=float(err[mask].mean()), mean_abs_px=float(np.abs(err[mask]).mean()))
    if dist is not None:
        out["median_distance_mm"] = float(np.median(dist[mask]))
    return out


def cut(data_dir, frames, per_side, seed, max_displacement_px):
    """(strips uint8 [N, ALONG, ACROSS, 3], offset px [N], alpha deg [N],
    distance to the limb mm [N])."""
    with open(os.path.join(data_dir, "manifest.json")) as f:
        manifest = json.load(f)
    if not manifest.get("complete", False):
        raise SystemExit(f"{data_dir}: dataset is incomplete (no complete manifest); regenerate it")
    radius = float(manifest["shaft_radius_mm"])
    default_light = manifest["options"]["render"]["light_offset_mm"]
    lights = {int(x["sequence"]): x["light_offset_mm"] for x in manifest.get("lights", [])}
    cams = [te.read_camera(os.path.join(data_dir, c)) for c in manifest["cameras"]]
    with open(os.path.join(data_dir, "ground_truth.csv")) as f:
        rows = [r for r in csv.DictReader(f) if r["visible"] == "1" and r["edges_valid"] == "1"]
    if not rows:
        raise SystemExit(f"{data_dir}: no frame with the tool's edges in view")
    rows = rows[::max(1, len(rows) // frames)] if frames > 0 else rows
    rng = np.random.default_rng(seed)
    strips, offsets, alphas, dists = [], [], [], []
    for r in rows:
        img = cv2.imread(os.path.join(data_dir, r["image"]), cv2.IMREAD_COLOR)
        if img is None:
            raise SystemExit(f"{data_dir}/{r['image']}: cannot read image")
        mask = cv2.imread(os.path.join(data_dir, r["mask"]), cv2.IMREAD_UNCHANGED) if r.get("mask") else None
        K, dist = cams[int(r["camera"])]
        tip = np.array([float(r[k]) for k in ("tip_x_mm", "tip_y_mm", "tip_z_mm")])
        axis = np.array([float(r[k]) for k in ("axis_x", "axis_y", "axis_z")])
        light = lights.get(int(r["sequence"]), default_light)
        sides = le.silhouettes(tip, axis, radius, K, dist, te.S_MM)
        limbs = le.limb_points(tip, axis, radius, te.S_MM)
        side_alpha = le.limb_light_angles_deg(limbs, radius, light)
        h, w = img.shape[:2]
        for sil, alpha, limb in zip(sides[:2], side_alpha, limbs[:2]):
            idx = te.stations(te.in_frame_px(sil, w, h))
            if len(idx) == 0:
                continue
            for k in rng.choice(idx, min(per_side, len(idx)), replace=False):
                c = te.cut_side_strip(img, mask, sil, sides[2], k, rng, max_displacement_px)
                if c is None:
                    continue
                strips.append(c[0])
                offsets.append(c[1])
                alphas.append(alpha[k])
                dists.append(np.linalg.norm(limb[k]))
    if not strips:
        raise SystemExit(f"{data_dir}: no strip could be cut (no side in view)")
    return np.stack(strips), np.array(offsets), np.array(alphas), np.array(dists)


def main():
    args = lean.parse_strip_arguments(
        __doc__, "a single-strip edge refiner (ONNX)",
        lambda ap: ap.add_argument("--frames", type=int, default=240, help="frames spread over the set (0: all)"))
    if le.onnx_is_paired(args.model):
        raise SystemExit(f"--model {args.model}: a paired model; this script scores single-strip models "
                         f"(train/edge_refiner_lean.py scores both)")
    if args.frames < 0 or args.per_side < 1:
        raise SystemExit("--frames must be >= 0 and --per-side >= 1")
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    strips, offsets, alpha, dist = cut(args.data, args.frames, args.per_side, args.seed, args.max_displacement_px)
    err = lean.predicted_offsets(args.model, strips) - offsets
    dark = lean.grey_beside_silhouette(strips, offsets)[0] < DARK_OUTSIDE
    classes = dict(away=alpha < -0.5, lit=alpha > 0.5, edge_on=np.abs(alpha) <= 0.5)
    rep = dict(data=args.data, model=args.model, all=summary(err, np.ones(len(err), bool)),
               by_side={k: dict(all=summary(err, m), dark_outside=summary(err, m & dark)) for k, m in classes.items()},
               by_alpha_deg={f"{lo}..{hi}": summary(err, (alpha >= lo) & (alpha < hi), dist)
                             for lo, hi in ALPHA_BINS_DEG})
    print(f"{args.data}: {len(err)} strips; lean = prediction - truth (px, + = into the shaft)")
    print(f"  all                    n={rep['all']['n']:5d} lean {rep['all']['mean_px']:+.3f}")
    for k, v in rep["by_side"].items():
        line = f"  {k:8s}               n={v['all']['n']:5d}"
        if v["all"]["n"]:
            line += f" lean {v['all']['mean_px']:+.3f}"
        if v["dark_outside"]["n"]:
            line += f"   dark outside n={v['dark_outside']['n']:5d} lean {v['dark_outside']['mean_px']:+.3f}"
        print(line)
    for k, v in rep["by_alpha_deg"].items():
        if v["n"]:
            print(f"  alpha {k:>8s} deg      n={v['n']:5d} lean {v['mean_px']:+.3f}  limb {v['median_distance_mm']:.0f} mm")
    with open(args.out, "w") as f:
        json.dump(rep, f, indent=2)


if __name__ == "__main__":
    main()
