#!/usr/bin/python3
"""The edge refiner's signed error across the true silhouette: does it lean
into the shaft (a positive error: the pair comes out narrow, the tip too
far), and where?

  /usr/bin/python3 train/edge_refiner_lean.py --data data/detector-test --out results/lean.json
  /usr/bin/python3 train/edge_refiner_lean.py --data data/detector-test \
      --model runs/edge-refiner/model.onnx --out results/lean-new.json

Strips are cut across the true silhouette of each frame's two sides exactly
as for training (train_edge_refiner.cut_strip_pairs: both sides at --per-side
places along the shaft, each
displaced across the side by up to --max-displacement-px), run through the
ONNX model with OpenCV DNN (the C++ path's library; a paired model given
each side's strip with the opposite one, a single model the side's own, so
both kinds are scored on the same strips), and the error
prediction − truth (px, along the strip's inward normal) is summarised:
overall, binned by the grey level just outside the silhouette and by
the contrast between just inside and just outside, and per sequence (the
lean one scene shares, which biases its depth; its RMS over the sequences
screens models — a screen, not a verdict: judge a candidate through the
pipeline, models/README.md). Why these bins: the
depth's bias on unseen scenes comes from sides where a dark shaft meets a
dark surround (models/README.md, "Not good enough yet").
Prints the table and writes it as JSON to --out.
"""
import argparse
import json
import os
import sys

import cv2
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_edge_refiner as le  # noqa: E402
import train_edge_refiner as te  # noqa: E402

GREY_BINS = [(0, 20), (20, 40), (40, 80), (80, 256)]
CONTRAST_BINS = [(-255, -20), (-20, -5), (-5, 5), (5, 20), (20, 256)]


def summary(err):
    if len(err) == 0:
        return dict(n=0)
    return dict(n=int(len(err)), mean_px=float(err.mean()), median_px=float(np.median(err)),
                mean_abs_px=float(np.abs(err).mean()))


def predicted_offsets(model_path, net_input):
    """The model's offsets (px) for [N, ALONG, across, 3] uint8 inputs, run
    with OpenCV DNN (the C++ path's library)."""
    net = cv2.dnn.readNetFromONNX(model_path)
    pred = []
    for i in range(0, len(net_input), 512):
        net.setInput(cv2.dnn.blobFromImages(list(net_input[i:i + 512]), 1.0 / 255.0))
        pred.append(net.forward().reshape(-1, 2)[:, 0])
    return np.concatenate(pred)


def grey_beside_silhouette(strips, offsets):
    """Mean grey levels 2-6 px outside and inside the true silhouette of each
    strip (the shaft is on the strip's right: column (ACROSS - 1) / 2 +
    offset): (outside [N], inside [N])."""
    grey = strips.astype(np.float32).mean(axis=3)
    col = np.clip(np.round((le.STRIP_ACROSS - 1) / 2 + offsets).astype(int), 6, le.STRIP_ACROSS - 7)
    outside = np.array([grey[i, :, c - 6:c - 2].mean() for i, c in enumerate(col)])
    inside = np.array([grey[i, :, c + 2:c + 6].mean() for i, c in enumerate(col)])
    return outside, inside


def parse_strip_arguments(description, model_help="an edge refiner (ONNX)", extra=None):
    """The lean scripts' common flags (a dataset, a model, the JSON to write,
    how strips are cut), plus `extra(ap)`'s; the model must exist."""
    ap = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="a lapose dataset at its scopes' full resolution")
    ap.add_argument("--model", default="models/lapose-edge-refiner.onnx", help=model_help)
    ap.add_argument("--out", required=True, help="JSON file to write")
    ap.add_argument("--per-side", type=int, default=4, help="strips per side of each frame")
    ap.add_argument("--max-displacement-px", type=float, default=3.0,
                    help="strips displaced across the side by at most this (px): where the refiner ends up")
    ap.add_argument("--seed", type=int, default=99)
    if extra:
        extra(ap)
    args = ap.parse_args()
    if not os.path.isfile(args.model):
        raise SystemExit(f"--model {args.model}: no such file")
    return args


def main():
    args = parse_strip_arguments(__doc__)
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    # The strips are cut once per set and recipe (a few seconds a hundred
    # frames) and reused beside the output: comparing models reads the same strips.
    cache = (f"{os.path.splitext(args.out)[0]}.pairs-{args.per_side}-{args.max_displacement_px:g}-"
             f"{args.seed}.npz")
    strips, other, offsets, sequences = te.cut_strip_pairs(args.data, cache, args.per_side, args.seed,
                                                           args.max_displacement_px)
    net_input = le.pair_input(strips, other) if le.onnx_is_paired(args.model) else strips
    err = predicted_offsets(args.model, net_input) - offsets
    outside, inside = grey_beside_silhouette(strips, offsets)
    contrast = inside - outside
    rep = dict(data=args.data, model=args.model, all=summary(err),
               by_outside_grey={f"{lo}-{hi}": summary(err[(outside >= lo) & (outside < hi)]) for lo, hi in GREY_BINS},
               by_contrast_in_minus_out={f"{lo}..{hi}": summary(err[(contrast >= lo) & (contrast < hi)])
                                         for lo, hi in CONTRAST_BINS})
    # Per sequence (one scene: lighting, surround, instrument): the lean that
    # a sequence shares is what biases its depth (the pair's width, both
    # sides' lean together), and it cancels in the overall mean; its RMS over
    # the sequences screens models (a lower RMS did not always mean a better
    # pipeline: the paired model, models/README.md; also
    # "Not good enough yet": r = 0.88 against the pipeline's width error at
    # the tip, per sequence).
    rep["by_sequence"] = {str(int(q)): summary(err[sequences == q]) for q in np.unique(sequences)}
    seq_means = np.array([v["mean_px"] for v in rep["by_sequence"].values()])
    rep["sequence_lean_rms_px"] = float(np.sqrt(np.mean(seq_means ** 2)))
    print(f"{args.data}: {len(err)} strips; error = prediction - truth (px, + = into the shaft)")
    print(f"  all                      n={rep['all']['n']:5d} mean {rep['all']['mean_px']:+.3f} "
          f"median {rep['all']['median_px']:+.3f} |e| {rep['all']['mean_abs_px']:.3f}")
    for title, table in (("grey outside", rep["by_outside_grey"]), ("contrast in-out", rep["by_contrast_in_minus_out"])):
        for k, v in table.items():
            if v["n"]:
                print(f"  {title:16s} {k:>9s} n={v['n']:5d} mean {v['mean_px']:+.3f} median {v['median_px']:+.3f} "
                      f"|e| {v['mean_abs_px']:.3f}")
    print(f"  per sequence: mean lean {seq_means.min():+.3f} to {seq_means.max():+.3f} px over {len(seq_means)} "
          f"sequences, RMS {rep['sequence_lean_rms_px']:.3f} px (x 2 sides: the width's bias)")
    with open(args.out, "w") as f:
        json.dump(rep, f, indent=2)


if __name__ == "__main__":
    main()
