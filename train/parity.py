#!/usr/bin/python3
"""PyTorch-vs-C++ parity of the detector: the same frames through the
PyTorch model (from its checkpoint) and through `lapose detect` (OpenCV DNN on
the exported ONNX); every point found by both must agree to --tolerance-px.

  ./build/lapose detect --input DATA --detector runs/detector/model.onnx --refiner none --orient-min-contrast 0 \
      --detector-recheck-jump 0 --out cpp.csv --max-frames 50
  /usr/bin/python3 train/parity.py --checkpoint runs/detector/checkpoint.pt --input DATA --cpp cpp.csv

With the point-1 refiner (lapose detect --refiner runs/refiner/model.onnx),
give its checkpoint too: --refiner-checkpoint runs/refiner/checkpoint.pt.
A detector with the offset head (train/train_offsets.py): --checkpoint is
that trainer's checkpoint (backbone and head); points 2-5 are then point 1
plus the offsets, as lapose detect places them by default. A detector with
the /4 head (train/train_quarter_head.py): that trainer's checkpoint.

The paper lost 1.5-2 px between PyTorch and ONNX (its Table 2); we require
< 0.1 px. Exit status 1 when any point differs by more, or when the two
disagree about which points are present.
"""
import argparse
import csv
import json
import math
import os
import sys

import cv2
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_detector as ld  # noqa: E402
import lapose_refiner as lr  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--input", required=True, help="the dataset or image folder given to lapose detect")
    ap.add_argument("--cpp", required=True, help="CSV written by lapose detect")
    ap.add_argument("--tolerance-px", type=float, default=0.1)
    ap.add_argument("--threshold", type=float, default=0.3)
    ap.add_argument("--input-size", type=int, nargs=2, metavar=("W", "H"), default=None,
                    help="the network input lapose detect ran at (the ONNX metadata's; default: the training size)")
    ap.add_argument("--refiner-checkpoint", default="", help="the refiner lapose detect ran with (--refiner)")
    ap.add_argument("--refiner-views", type=int, default=1, choices=(1, 2, 4, 8),
                    help="the --refiner-views lapose detect ran with")
    ap.add_argument("--out", default="", help="optional JSON report")
    args = ap.parse_args()
    torch.set_num_threads(2)
    if args.input_size:
        ld.INPUT_W, ld.INPUT_H = args.input_size  # ld.letterbox reads these
    ck = torch.load(args.checkpoint)
    with_offsets = any(k.startswith("offsets.") for k in ck["model"])
    quarter = any(k.startswith("head.out.") for k in ck["model"])
    if with_offsets:  # train_offsets.py: a BatchNorm-folded backbone plus the head
        net = ld.ShaftNet(1.0, norm=False)
        model = ld.ShaftNetWithOffsets(net, ld.OffsetHead(net.channels, ck["args"].get("head_width", 96)))
    elif quarter:  # train_quarter_head.py: a BatchNorm-folded backbone plus the /4 head
        import train_quarter_head
        train_quarter_head.use_quarter_stride()
        net = ld.ShaftNet(1.0, norm=False)
        model = ld.ShaftNetQuarter(net, ld.QuarterHead(net.channels, ck["args"].get("head_width", 32)))
    else:
        model = ld.ShaftNet(ck["args"].get("width", 1.0))
    model.load_state_dict(ck["model"])
    model.eval()
    refiner = None
    if args.refiner_checkpoint:
        ck_r = torch.load(args.refiner_checkpoint)
        refiner = lr.RefineNet()
        refiner.load_state_dict(ck_r["model"])
        refiner.eval()
        reference_width = ck_r["args"]["reference_width"]
    diffs, mismatched, compared, shifts = [], 0, 0, []
    with open(args.cpp) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{args.cpp}: no frames")
    with torch.no_grad():
        for r in rows:
            img = cv2.imread(os.path.join(args.input, r["image"]), cv2.IMREAD_COLOR)
            if img is None:
                raise SystemExit(f"cannot read {r['image']} under {args.input}")
            lb, s = ld.letterbox(img)
            x = torch.from_numpy(lb.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
            outs = model(x)
            dec = ld.decode(outs[0][0].numpy(), args.threshold)
            if with_offsets and dec[0][2] > 0:
                def in_frame(u_in, v_in):
                    u, v = ld.from_input(u_in, s), ld.from_input(v_in, s)
                    return -0.5 <= u <= img.shape[1] - 0.5 and -0.5 <= v <= img.shape[0] - 0.5
                heat_pts = [(d[0], d[1]) if d[2] > 0 and in_frame(d[0], d[1]) else None for d in dec[1:]]
                placed = ld.decode_offsets(outs[2][0].numpy(), dec[0][:2], heat_pts)
                # A point absent from its heatmap, or beyond the frame there, stays absent (as in C++).
                dec = [dec[0]] + [(placed[k - 1][0], placed[k - 1][1], dec[k][2]) if heat_pts[k - 1] else (0.0, 0.0, 0.0)
                                  for k in range(1, 5)]
            for k in range(5):
                u_in, v_in, conf = dec[k]
                py_present = conf > 0
                u, v = ld.from_input(u_in, s), ld.from_input(v_in, s)
                if py_present:
                    py_present = -0.5 <= u <= img.shape[1] - 0.5 and -0.5 <= v <= img.shape[0] - 0.5
                if py_present and k == 0 and refiner is not None:
                    u0, v0 = u, v
                    u, v, _ = lr.refine(refiner, img, u, v, reference_width, args.refiner_views)
                    shifts.append(math.hypot(u - u0, v - v0))  # what the refiner did, to see it was compared
                cpp_present = float(r[f"p{k + 1}_conf"]) > 0
                if py_present != cpp_present:
                    # A confidence right at the threshold may fall either way.
                    if abs(conf - args.threshold) > 1e-3 and abs(float(r[f"p{k + 1}_conf"]) - args.threshold) > 1e-3:
                        mismatched += 1
                    continue
                if py_present:
                    compared += 1
                    diffs.append(math.hypot(u - float(r[f"p{k + 1}_u"]), v - float(r[f"p{k + 1}_v"])))
    d = np.array(diffs) if diffs else np.zeros(1)
    rep = dict(frames=len(rows), points_compared=compared, presence_mismatches=mismatched,
               max_px=float(d.max()), mean_px=float(d.mean()), median_px=float(np.median(d)),
               tolerance_px=args.tolerance_px)
    if refiner is not None:
        rep["refiner_median_shift_px"] = float(np.median(shifts)) if shifts else float("nan")
    print(json.dumps(rep, indent=2))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(rep, f, indent=2)
    ok = compared > 0 and mismatched == 0 and rep["max_px"] < args.tolerance_px
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
