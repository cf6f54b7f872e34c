#!/usr/bin/python3
"""Trains the edge refiner (train/lapose_edge_refiner.py) and exports it to ONNX.

  /usr/bin/python3 train/train_edge_refiner.py --data data/train-edges \
      --data data/train-edges-variety --test data/detector-test \
      --out runs/edge-refiner --steps 24000 --seed 13
  (resumes from runs/edge-refiner/checkpoint.pt when it exists; the shipped
  model's data sets and flags: scripts/train-detector.sh)

Training samples are strips cut across the true silhouette of the shaft's
two sides in generated 1920x1080 frames (the exact tangent lines of the
cylinder, projected with the scope's distortion), each displaced across the
side the way the hand-made refinement misses it (mostly within a pixel or
two, some by up to --max-displacement-px, default 20) and turned by a fraction of a degree; the target
is the silhouette's offset along the strip's normal. Strips are cut once
into OUT/strips-*.npz; photometric augmentations (gain, colour cast,
contrast, noise) are drawn per batch, and with --blur-fraction a motion
blur across the side (motion_blur below). Every tenth sequence is validation;
--test cuts strips the same way from a set the network never saw.

With --paired the network also sees the opposite side (lapose_edge_refiner
pair_input): both sides' strips are cut at the same places along the shaft,
each side in turn the one placed, and the model's metadata says paired = 1
(the C++ refiner then cuts the opposite side's strip beside each of its own).

Writes into --out: checkpoint.pt, train_log.csv, curves.png, model.onnx,
validation.json (offset error before = the displacement, and after, px).
"""
import argparse
import csv
import json
import math
import os
import sys
import time

import cv2
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_detector as ld  # noqa: E402
import lapose_edge_refiner as le  # noqa: E402
from train_detector import (add_stop_after_argument, cosine_lr, log, plot_curves, resume, run_facts,  # noqa: E402
                            save_checkpoint, stop_on_signal, stop_requested, stopped_early, training_metadata,
                            write_metadata, write_train_log)

MIN_TIP_DISTANCE_MM = 2.5  # strips start behind the head (the C++ side: 0.6 pair widths from the tip end)
BORDER_PX = 30             # a strip's centre at least this far inside the frame
S_MM = np.arange(0.0, 150.0, 0.5)  # axial samples of the shaft's silhouettes (mm from the tip)


def read_camera(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise SystemExit(f"{path}: cannot read camera calibration")
    K, dist = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    fs.release()
    return K, dist.reshape(-1)


def cross2(u, v):
    return u[0] * v[1] - u[1] * v[0]


def displacement(rng, max_px=20.0):
    """Signed px across the side: where the hand-made refinement leaves a
    side (most within 1-2 px; shadow borders and faded rims 2-10 px, a
    wholly wrong line on a near, wide shaft up to 20)."""
    r = rng.random()
    if r < 0.6:
        return rng.normal(0, 1.5)
    if r < 0.85:
        return rng.normal(0, 4.0)
    return rng.uniform(-max_px, max_px)


def cut_side_strip(img, mask, sil, mid, k, rng, max_displacement_px):
    """One strip across side `sil` (its projected samples; `mid` the axis's)
    at sample k: its direction jittered, displaced across the side and shifted
    along it; (strip, offset px to the true side along the strip's normal),
    or None where the side has no direction or something else covers it
    (the label mask)."""
    q = sil[k]
    t_true = sil[k + 1] - sil[k - 1]
    if not np.linalg.norm(t_true) > 0:
        return None
    t_true = t_true / np.linalg.norm(t_true)
    n_true = np.array([-t_true[1], t_true[0]])
    if np.dot(mid[k] - q, n_true) < 0:
        n_true = -n_true
    if mask is not None:
        a = np.round(q + 2.0 * n_true).astype(int)
        b = np.round(q - 2.0 * n_true).astype(int)
        if mask[a[1], a[0]] != 1 or mask[b[1], b[0]] == 1:
            return None  # something else covers the side here
    ang = math.radians(rng.normal(0, 0.7))
    c, s = math.cos(ang), math.sin(ang)
    t = np.array([c * t_true[0] - s * t_true[1], s * t_true[0] + c * t_true[1]])
    n = np.array([-t[1], t[0]])
    if np.dot(n, n_true) < 0:
        n = -n
    p = q - displacement(rng, max_displacement_px) * n_true + rng.uniform(-4, 4) * t_true
    # Where p + k n crosses the true side (the line through q along t_true).
    return le.cut_strip(img, p, t, n), cross2(q - p, t_true) / cross2(n, t_true)


def in_frame_px(sil, w, h):
    """Which samples of a projected side lie BORDER_PX inside a w x h frame."""
    return (np.isfinite(sil).all(1) & (sil[:, 0] > BORDER_PX) & (sil[:, 0] < w - 1 - BORDER_PX) &
            (sil[:, 1] > BORDER_PX) & (sil[:, 1] < h - 1 - BORDER_PX))


def stations(in_frame):
    """Indices into S_MM a strip may be cut at: behind the head, inside the
    frame, and not an end sample (a side's direction needs both neighbours)."""
    ok = (S_MM >= MIN_TIP_DISTANCE_MM) & in_frame
    ok[0] = ok[-1] = False
    return np.where(ok)[0]


def tool_frames(data_dir, rng, recompress_fraction, what):
    """A set's frames with the whole shaft's silhouette known: yields (frame
    image, label mask or None, sequence id numbered over the set, (left, right,
    axis) projected at S_MM). A `recompress_fraction` of the frames is
    JPEG-encoded again at quality 20-70 first: 8x8-block quantisation and
    4:2:0 chroma, as scope video's codecs leave them (the generator's frames
    are JPEG at 90). Progress is logged as `what` counted so far (a
    callable)."""
    with open(os.path.join(data_dir, "manifest.json")) as f:
        manifest = json.load(f)
    if not manifest.get("complete", False):
        raise SystemExit(f"{data_dir}: dataset is incomplete (no complete manifest); regenerate it")
    radius = float(manifest["shaft_radius_mm"])
    cams = [read_camera(os.path.join(data_dir, c)) for c in manifest["cameras"]]
    seq_ids = {}
    with open(os.path.join(data_dir, "ground_truth.csv")) as f:
        rows = list(csv.DictReader(f))
    for fi, r in enumerate(rows):
        if fi % 250 == 0:
            log(f"{data_dir}: frame {fi}/{len(rows)}, {what()}")
        if r["visible"] != "1" or r["edges_valid"] != "1":
            continue
        img = cv2.imread(os.path.join(data_dir, r["image"]), cv2.IMREAD_COLOR)
        mask = cv2.imread(os.path.join(data_dir, r["mask"]), cv2.IMREAD_UNCHANGED) if r.get("mask") else None
        if img is None:
            raise SystemExit(f"{data_dir}/{r['image']}: cannot read image")
        if recompress_fraction > 0 and rng.random() < recompress_fraction:
            quality = int(rng.integers(20, 71))
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, quality])
            img = cv2.imdecode(buf, cv2.IMREAD_COLOR)
        K, dist = cams[int(r["camera"])]
        tip = np.array([float(r[k]) for k in ("tip_x_mm", "tip_y_mm", "tip_z_mm")])
        axis = np.array([float(r[k]) for k in ("axis_x", "axis_y", "axis_z")])
        # Sequence numbers restart per scope: number them over the set.
        yield (img, mask, seq_ids.setdefault((r["camera"], r["sequence"]), len(seq_ids)),
               le.silhouettes(tip, axis, radius, K, dist, S_MM))


def cut_strips(data_dir, path, per_side, seed, max_displacement_px=20.0, recompress_fraction=0.0):
    """(strips [N, ALONG, ACROSS, 3] uint8, offset px [N], sequence id [N]),
    `per_side` strips across each side of each frame (tool_frames; its
    `recompress_fraction`); cached at `path`."""
    if os.path.exists(path):
        z = np.load(path)
        return z["strips"], z["offsets"], z["sequence"]
    rng = np.random.default_rng(seed)
    strips, offsets, seqs = [], [], []
    for img, mask, sq, (left, right, mid) in tool_frames(data_dir, rng, recompress_fraction,
                                                        lambda: f"{len(strips)} strips"):
        h, w = img.shape[:2]
        for sil in (left, right):
            idx = stations(in_frame_px(sil, w, h))
            if len(idx) == 0:
                continue
            for k in rng.choice(idx, per_side):
                cut = cut_side_strip(img, mask, sil, mid, k, rng, max_displacement_px)
                if cut is None:
                    continue
                strips.append(cut[0])
                offsets.append(cut[1])
                seqs.append(sq)
    if not strips:
        raise SystemExit(f"{data_dir}: no frame gave a strip (no tool frame with a side in view)")
    strips, offsets, seqs = np.stack(strips), np.array(offsets, np.float32), np.array(seqs)
    np.savez(path, strips=strips, offsets=offsets, sequence=seqs)
    return strips, offsets, seqs


def cut_strip_pairs(data_dir, path, per_frame, seed, max_displacement_px=20.0, recompress_fraction=0.0):
    """Both sides' strips at `per_frame` axial samples of each frame, each
    side cut, displaced and turned on its own (cut_side_strip) and each pair
    giving two samples, either side as the one placed: (own [N, ALONG,
    ACROSS, 3] uint8, the opposite side's [N, ...], own's offset px [N],
    sequence id [N]); cached at `path`. `recompress_fraction` as in
    tool_frames."""
    if os.path.exists(path):
        z = np.load(path)
        return z["own"], z["other"], z["off"], z["seq"]
    rng = np.random.default_rng(seed)
    own, other, offs, seqs = [], [], [], []
    for img, mask, sq, (left, right, mid) in tool_frames(data_dir, rng, recompress_fraction,
                                                        lambda: f"{len(own)} strips in pairs"):
        h, w = img.shape[:2]
        idx = stations(in_frame_px(left, w, h) & in_frame_px(right, w, h))
        if len(idx) == 0:
            continue
        for k in rng.choice(idx, per_frame):
            a = cut_side_strip(img, mask, left, mid, k, rng, max_displacement_px)
            b = cut_side_strip(img, mask, right, mid, k, rng, max_displacement_px)
            if a is None or b is None:
                continue
            own += [a[0], b[0]]
            other += [b[0], a[0]]
            offs += [a[1], b[1]]
            seqs += [sq, sq]
    if not own:
        raise SystemExit(f"{data_dir}: no frame gave a pair of strips (no tool frame with both sides in view)")
    own, other, offs, seqs = np.stack(own), np.stack(other), np.array(offs, np.float32), np.array(seqs)
    np.savez(path, own=own, other=other, off=offs, seq=seqs)
    return own, other, offs, seqs


def load_strips(data_dir, path_stem, per_side, seed, max_displacement_px, recompress_fraction, paired):
    """The network's input strips for one set: (strips uint8 [N, ALONG,
    across, 3], offset px [N], sequence id [N]). Paired: per_side axial
    samples a frame, each giving both sides' samples (pair_input)."""
    if not paired:
        return cut_strips(data_dir, path_stem + ".npz", per_side, seed, max_displacement_px, recompress_fraction)
    own, other, offs, seqs = cut_strip_pairs(data_dir, path_stem + "-paired.npz", per_side, seed,
                                             max_displacement_px, recompress_fraction)
    return le.pair_input(own, other), offs, seqs


def blur_strips(strips, rng, fraction, max_px, paired):
    """motion_blur, a paired input's two halves each on its own (a smear
    must not carry one side's strip into the other's)."""
    if not paired:
        return motion_blur(strips, rng, fraction, max_px)
    half = strips.shape[2] // 2
    return np.concatenate([motion_blur(strips[:, :, :half], rng, fraction, max_px),
                           motion_blur(strips[:, :, half:], rng, fraction, max_px)], axis=2)


def motion_blur(strips, rng, fraction, max_px):
    """A `fraction` of the strips smeared across the side by a box of 2 to
    `max_px` px, in linear light (the sensor integrates light, then the
    camera applies its gamma), borders replicated. Why: a side moving across
    itself during the 1/60 s exposure is a ramp as wide as the motion, and
    the frames hold few such sides (a tip at 25 mm/s smears ~6 px at 1080p;
    the quick end of a trainee's moves, 50+ mm/s, 10-25 px), so the network
    put a heavily blurred side at the ramp's foot, 3-5 px inside
    (models/README.md). A box symmetric about the silhouette keeps the
    coverage's midpoint, and so the label; smearing the background with it
    is the scope moving as well."""
    if fraction <= 0:
        return strips
    pick = np.where(rng.random(len(strips)) < fraction)[0]
    if len(pick) == 0:
        return strips
    out = strips.copy()
    lengths = rng.uniform(2.0, max_px, len(pick))
    for i, length in zip(pick, lengths):
        lin = (strips[i].astype(np.float32) / 255.0) ** 2.2
        # A box of fractional length: whole taps of weight 1 and two end taps
        # carrying the remainder, so the smear's width varies continuously.
        half = length / 2.0
        c = int(np.ceil(half))
        k = 2 * c + 1
        kernel = np.zeros(k, np.float32)
        for j in range(k):
            lo, hi = j - c - 0.5, j - c + 0.5
            kernel[j] = max(0.0, min(hi, half) - max(lo, -half))
        kernel /= kernel.sum()
        lin = cv2.filter2D(lin, -1, kernel.reshape(1, -1), borderType=cv2.BORDER_REPLICATE)
        out[i] = np.clip(255.0 * lin ** (1 / 2.2) + 0.5, 0, 255).astype(np.uint8)
    return out


def augment(strips, rng, gain_range=(0.6, 1.4), contrast_range=(0.7, 1.3)):
    """Photometric only (geometry would move the label): gain, colour cast,
    contrast about the strip's mean, sensor noise; and the strip read
    backwards along the side (rows flipped), which keeps the label."""
    x = strips.astype(np.float32)
    n = len(x)
    gain = rng.uniform(*gain_range, (n, 1, 1, 1)) * rng.uniform(0.9, 1.1, (n, 1, 1, 3))
    mean = x.mean(axis=(1, 2, 3), keepdims=True)
    contrast = rng.uniform(*contrast_range, (n, 1, 1, 1))
    x = (mean + (x - mean) * contrast) * gain
    x += rng.normal(0, 1, x.shape) * rng.uniform(0, 4, (n, 1, 1, 1))
    flip = rng.random(n) < 0.5
    x[flip] = x[flip, ::-1]
    return np.clip(x, 0, 255).astype(np.uint8)


def predict(model, strips, batch=1024):
    model.eval()
    out = []
    with torch.no_grad():
        for i in range(0, len(strips), batch):
            out.append(model(le.to_tensor(strips[i:i + batch])).numpy())
    model.train()
    return np.concatenate(out)


def evaluate(model, strips, offsets, max_offset_px):
    """Offset error before (the displacement the strip was cut with) and
    after (the network's), px; refused = |prediction| > max_offset_px."""
    pred = predict(model, strips)
    err = np.abs(pred[:, 0] - offsets)
    before = np.abs(offsets)
    near = before <= 3
    return dict(strips=int(len(strips)), before_mean_px=float(before.mean()), after_mean_px=float(err.mean()),
                after_median_px=float(np.median(err)), after_p95_px=float(np.percentile(err, 95)),
                after_mean_px_within_3px=float(err[near].mean()) if near.any() else None,
                refused=int((np.abs(pred[:, 0]) > max_offset_px).sum()),
                scale_median_px=float(np.median(np.exp(pred[:, 1]))))


def export_onnx(model, path, extra, max_offset_px):
    import onnx
    model.eval()
    paired = model.across == 2 * le.STRIP_ACROSS
    x = torch.zeros(1, 3, le.STRIP_ALONG, model.across)
    torch.onnx.export(model, x, path, input_names=["strips"], output_names=["offset_logscale"], opset_version=11,
                      do_constant_folding=True, dynamic_axes={"strips": {0: "n"}, "offset_logscale": {0: "n"}})
    m = onnx.load(path)
    meta = {"lapose_format": "lapose-edge-refiner-v1", "strip_along": str(le.STRIP_ALONG),
            "strip_across": str(le.STRIP_ACROSS), "max_offset_px": str(max_offset_px),
            "paired": "1" if paired else "0",
            "input_layout": ("NCHW BGR, pixel/255, the opposite side's strip (strip_across px) on the left and the "
                             "side's own on the right, each across its side with the shaft toward the middle"
                             if paired else "NCHW BGR, pixel/255, strips across a side, shaft on the right") +
                            " (train/lapose_edge_refiner.py)",
            "output": "offset (px along the strip's inward normal), log Laplace scale (px)"}
    write_metadata(m, path, meta, extra)


def onnx_parity(model, onnx_path, strips):
    """Largest offset difference (px) between PyTorch and OpenCV DNN (the C++
    path's library) on the same strips: the ONNX conversion's loss (the
    paper lost 1.5-2 px there; we require < 0.1)."""
    net = cv2.dnn.readNetFromONNX(onnx_path)
    torch_out = predict(model, strips)[:, 0]
    cv_out = []
    for i in range(0, len(strips), 256):
        blob = cv2.dnn.blobFromImages(list(strips[i:i + 256]), 1.0 / 255.0)
        net.setInput(blob)
        cv_out.append(net.forward().reshape(-1, 2)[:, 0])
    return float(np.abs(np.concatenate(cv_out) - torch_out).max())


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", required=True, help="lapose dataset folder at 1920x1080 (repeatable)")
    ap.add_argument("--test", default="", help="a dataset the network never saw: its strip error in validation.json")
    ap.add_argument("--out", required=True)
    ap.add_argument("--strips-per-side", type=int, default=16, help="strips cut across each side of each frame")
    ap.add_argument("--max-displacement-px", type=float, default=20.0,
                    help="the widest displacement a training strip is cut with (px; the largest offset the model "
                         "returns is 1.2x this, in its metadata)")
    ap.add_argument("--recompress-fraction", type=float, default=0.0,
                    help="fraction of training frames JPEG-encoded again at quality 20-70 before strips are cut "
                         "(video compression; the test set stays as generated)")
    ap.add_argument("--blur-fraction", type=float, default=0.0,
                    help="fraction of training strips smeared across the side (motion blur, linear light; the "
                         "label stays); 0: none")
    ap.add_argument("--max-blur-px", type=float, default=16.0, help="the widest smear (px)")
    ap.add_argument("--gain-range", type=float, nargs=2, default=[0.6, 1.4], metavar=("LO", "HI"),
                    help="photometric augmentation: a strip's grey levels multiplied by a gain drawn in [LO, HI]")
    ap.add_argument("--contrast-range", type=float, nargs=2, default=[0.7, 1.3], metavar=("LO", "HI"),
                    help="photometric augmentation: a strip's contrast about its mean scaled by a factor in [LO, HI]")
    ap.add_argument("--paired", action="store_true",
                    help="the network also sees the opposite side's strip at the same place along the shaft "
                         "(lapose_edge_refiner.pair_input; twice the work per strip)")
    ap.add_argument("--width", type=int, default=1,
                    help="every layer's channels times this: 1 the plain network (the small-frame edge refiner's), "
                         "2 twice the channels and about 4x the work (the native edge refiner's, "
                         "scripts/train-detector.sh)")
    ap.add_argument("--channels-last", action="store_true",
                    help="train in channels-last memory format: the same float32 arithmetic in another order, "
                         "0.73x the training time at --width 2 here; measured, not in the recipe (models/README.md, "
                         "\"Why the recipe takes about 2 h 30 min\")")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--val-every-seq", type=int, default=10, help="every N-th sequence is validation")
    ap.add_argument("--eval-every", type=int, default=500)
    ap.add_argument("--checkpoint-every", type=int, default=250)
    ap.add_argument("--log-every", type=int, default=100)
    ap.add_argument("--export-only", action="store_true", help="export OUT/checkpoint.pt to OUT/model.onnx and stop")
    add_stop_after_argument(ap)
    args = ap.parse_args()
    args.init = ""
    for name, (lo, hi) in (("--gain-range", args.gain_range), ("--contrast-range", args.contrast_range)):
        if not 0.0 < lo <= hi:
            raise SystemExit(f"{name} {lo:g} {hi:g}: must be 0 < LO <= HI")
    if args.width < 1:
        raise SystemExit(f"--width {args.width}: must be 1 or more")
    if not 0.0 <= args.blur_fraction <= 1.0:
        raise SystemExit(f"--blur-fraction {args.blur_fraction}: must be in [0, 1]")
    if not 2.0 <= args.max_blur_px <= 0.5 * le.STRIP_ACROSS:
        raise SystemExit(f"--max-blur-px {args.max_blur_px}: must be in [2, {le.STRIP_ACROSS // 2}] (half the strip)")

    ld.keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    for d in args.data + ([args.test] if args.test else []):
        if not os.path.isdir(d):
            raise SystemExit(f"{d}: no such folder (generate it with lapose generate)")
    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    if os.path.exists(ckpt_path):
        was = torch.load(ckpt_path, map_location="cpu").get("args", {})
        was_paired = bool(was.get("paired", False))
        if was_paired != args.paired:
            raise SystemExit(f"{ckpt_path}: trained {'with' if was_paired else 'without'} --paired; give the same "
                             f"flag to resume, or another --out")
        was_channels_last = bool(was.get("channels_last", False))
        if was_channels_last != args.channels_last and not args.export_only:
            raise SystemExit(f"{ckpt_path}: trained {'with' if was_channels_last else 'without'} --channels-last; "
                             f"give the same flag to resume (the floats follow it), or another --out")
        was_width = int(was.get("width", 1))
        if was_width != args.width:
            if not args.export_only:
                raise SystemExit(f"{ckpt_path}: trained with --width {was_width}; give the same to resume, "
                                 f"or another --out")
            args.width = was_width  # an export builds the network the run trained
    model = le.EdgeNet(2 * le.STRIP_ACROSS if args.paired else le.STRIP_ACROSS, args.width)
    # Why a flag and not the default: the floats follow the memory format,
    # the shipped files were trained without it, and the one model trained
    # with it measured mixed through the pipeline (models/README.md).
    memory_format = torch.channels_last if args.channels_last else torch.contiguous_format
    model = model.to(memory_format=memory_format)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    warmup = min(200, args.steps // 10)
    step, log_rows, rng = resume(ckpt_path, model, opt, args.seed)
    # network_width only where it is not 1: the width-1 models' files stay
    # what they were (their md5 in models/README.md).
    meta = lambda run=args: training_metadata(  # noqa: E731
        run, step, strips_per_side=run.strips_per_side,
        **({"network_width": run.width} if run.width != 1 else {}))
    # The largest offset the C++ path takes from this model (its metadata):
    # a fifth beyond the widest displacement it was trained on.
    max_offset_px = 1.2 * args.max_displacement_px
    if args.export_only:
        if not os.path.exists(ckpt_path):
            raise SystemExit(f"--export-only: no checkpoint at {ckpt_path}")
        run = run_facts(args, ckpt_path)  # the run's seed, data, strips and displacement, not this command's
        export_onnx(model, os.path.join(args.out, "model.onnx"), meta(run), 1.2 * run.max_displacement_px)
        log(f"exported {os.path.join(args.out, 'model.onnx')} from step {step}")
        return

    parts = [load_strips(d, os.path.join(args.out, f"strips-{i}"), args.strips_per_side, args.seed + i,
                         args.max_displacement_px, args.recompress_fraction, args.paired)
             for i, d in enumerate(args.data)]
    strips = np.concatenate([p[0] for p in parts])
    offsets = np.concatenate([p[1] for p in parts])
    seqs = np.concatenate([p[2] + 100000 * i for i, p in enumerate(parts)])
    val = (seqs % args.val_every_seq) == (args.val_every_seq - 1)
    train_idx, val_idx = np.where(~val)[0], np.where(val)[0]
    log(f"{len(train_idx)} training strips, {len(val_idx)} validation strips")

    def checkpoint():
        save_checkpoint(ckpt_path, rng, model=model.state_dict(), optimizer=opt.state_dict(), step=step,
                        log=log_rows, args=vars(args))

    stop = stop_on_signal()
    model.train()
    t_start = time.time()
    acc = dict(loss=0.0, l1=0.0, n=0)
    while step < args.steps and not stop_requested(stop, step, args.stop_after):
        for g in opt.param_groups:
            g["lr"] = cosine_lr(step, args.steps, args.lr, warmup)
        pick = rng.choice(train_idx, args.batch)
        # One gain, cast, contrast and flip for a paired input's two halves:
        # the same scene's light on both sides.
        x = le.to_tensor(augment(blur_strips(strips[pick], rng, args.blur_fraction, args.max_blur_px, args.paired),
                                 rng, args.gain_range, args.contrast_range))
        y = torch.from_numpy(offsets[pick])
        out = model(x.contiguous(memory_format=memory_format))
        # Laplace negative log-likelihood: an L1 on the offset that also
        # learns how far to trust each strip (the line fit weighs by it).
        log_b = out[:, 1].clamp(-4, 4)
        l1 = (out[:, 0] - y).abs()
        loss = (l1 * torch.exp(-log_b) + log_b).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        acc["loss"] += float(loss)
        acc["l1"] += float(l1.mean())
        acc["n"] += 1
        if step % args.log_every == 0:
            row = dict(kind="train", step=step, time_s=time.time() - t_start,
                       lr=cosine_lr(step, args.steps, args.lr, warmup), loss=acc["loss"] / acc["n"],
                       l1=acc["l1"] / acc["n"])
            log_rows.append(row)
            acc = dict(loss=0.0, l1=0.0, n=0)
            log(f"step {step}/{args.steps} NLL {row['loss']:.3f}, L1 {row['l1']:.3f} px, lr {row['lr']:.2e}, "
                f"{row['time_s']:.0f} s")
        if step % args.eval_every == 0 or step == args.steps:
            v = evaluate(model, strips[val_idx], offsets[val_idx], max_offset_px)
            log_rows.append(dict(kind="val", step=step, val_px=v["after_mean_px"]))
            log(f"validation @ {step}: offset {v['before_mean_px']:.2f} -> {v['after_mean_px']:.3f} px mean "
                f"(median {v['after_median_px']:.3f}, p95 {v['after_p95_px']:.2f}; displaced <= 3 px: "
                f"{v['after_mean_px_within_3px']:.3f})")
            plot_curves(log_rows, os.path.join(args.out, "curves.png"), (("Laplace NLL", "loss"), ("L1 (px)", "l1")))
        if step % args.checkpoint_every == 0:
            checkpoint()
    checkpoint()
    write_train_log(os.path.join(args.out, "train_log.csv"), log_rows,
                    ["kind", "step", "time_s", "lr", "loss", "l1", "val_px"])
    if stopped_early(stop, step, args.steps):
        return
    result = dict(validation=evaluate(model, strips[val_idx], offsets[val_idx], max_offset_px))
    if args.test:
        ts, to, _ = load_strips(args.test, os.path.join(args.out, "strips-test"), args.strips_per_side,
                                args.seed + 1000, args.max_displacement_px, 0.0, args.paired)
        result["test"] = dict(evaluate(model, ts, to, max_offset_px), data=args.test)
        log(f"test {args.test}: offset {result['test']['before_mean_px']:.2f} -> "
            f"{result['test']['after_mean_px']:.3f} px mean (median {result['test']['after_median_px']:.3f})")
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(result, f, indent=2)
    onnx_path = os.path.join(args.out, "model.onnx")
    export_onnx(model, onnx_path, meta(), max_offset_px)
    result["parity_max_offset_diff_px"] = onnx_parity(model, onnx_path, strips[val_idx[:2000]])
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(result, f, indent=2)
    log(f"exported {onnx_path}; PyTorch vs OpenCV DNN: max offset difference "
        f"{result['parity_max_offset_diff_px']:.2e} px on {min(2000, len(val_idx))} validation strips")
    if result["parity_max_offset_diff_px"] >= 0.1:
        raise SystemExit("ONNX parity failed: the exported model differs from PyTorch by >= 0.1 px")


if __name__ == "__main__":
    main()
