#!/usr/bin/python3
"""Trains the point-1 refiner (train/lapose_refiner.py) and exports it to ONNX.

  /usr/bin/python3 train/train_refiner.py --data data/train-a --data data/train-b \
      --out runs/refiner --steps 15000 --seed 11
  (resumes from runs/refiner/checkpoint.pt when it exists)

Training samples are crops around the true point 1 of generated frames, with
the crop's centre displaced the way the detector misses it (a few px, now
and then far more), rotated, scaled, flipped and given the detector's
photometric augmentations; the target is the true point 1 in the crop.
Patches are cut once from the frames (resized to --reference-width, the
scale inference crops at, when they are not that wide) into OUT/patches.npz.

Writes into --out: checkpoint.pt, train_log.csv, curves.png, model.onnx,
validation.json (crop-centre displacement before, point error after, in px
of a 1920-wide frame).
"""
import argparse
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
import lapose_refiner as lr  # noqa: E402
from train_detector import (add_init_argument, add_stop_after_argument, cosine_lr, log, plot_curves,  # noqa: E402
                            resume, run_facts, save_checkpoint, stop_on_signal, stop_requested, stopped_early,
                            training_metadata, write_metadata, write_train_log)

PATCH = 160  # room for the displaced, rotated and scaled crop


def cut_patches(data_dirs, path, reference_width):
    """(patches [N, PATCH, PATCH, 3], point in patch px [N, 2], sequence id [N])
    for every frame with point 1 in view; cached at `path`."""
    if os.path.exists(path):
        z = np.load(path)
        return z["patches"], z["points"], z["sequence"]
    patches, points, seqs = [], [], []
    for di, d in enumerate(data_dirs):
        _, rows = ld.read_rows(d)
        for i, r in enumerate(rows):
            if not r["present"][0]:
                continue
            img = cv2.imread(r["image"], cv2.IMREAD_COLOR)
            if img is None:
                raise SystemExit(f"{r['image']}: cannot read image")
            u, v = r["pts"][0]
            if img.shape[1] != reference_width:
                # Seen at the scale inference sees it (lapose_refiner.crop_roi).
                s = reference_width / img.shape[1]
                img = cv2.resize(img, (reference_width, int(round(img.shape[0] * s))),
                                 interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
                u, v = (u + 0.5) * s - 0.5, (v + 0.5) * s - 0.5
            x0, y0 = int(round(u)) - PATCH // 2, int(round(v)) - PATCH // 2
            patches.append(lr.cut_roi(img, x0, y0, PATCH))
            points.append((u - x0, v - y0))
            seqs.append(di * 100000 + r["sequence"])
            if i % 1000 == 0:
                log(f"patches {d}: {i}/{len(rows)}")
    patches, points, seqs = np.stack(patches), np.array(points, np.float32), np.array(seqs)
    np.savez(path, patches=patches, points=points, sequence=seqs)
    return patches, points, seqs


def displacement(rng):
    """Where the detector puts the crop centre relative to the true point, in
    px of a 1920-wide frame: mostly near (its point 1 is ~3 px off per axis;
    drawn wider, which the refiner learns from), some far (up to ~3x its 99th
    percentile)."""
    if rng.random() < 0.75:
        return rng.normal(0, 6.0, 2)
    return rng.uniform(-28, 28, 2)


def make_sample(patch, q, rng, aug, reference_width, strong=True):
    # Displacements are drawn in 1920-wide px and applied in crop px.
    d = (displacement(rng) if strong else rng.normal(0, 6.0, 2)) * reference_width / 1920.0
    s, ang, flip = 1.0, 0.0, 1.0
    if strong:
        s = math.exp(rng.uniform(math.log(0.75), math.log(1.33)))
        ang = rng.uniform(0, 2 * math.pi) if rng.random() < 0.75 else 0.0
        flip = -1.0 if rng.random() < 0.5 else 1.0
    c, sn = math.cos(ang) * s, math.sin(ang) * s
    a = np.array([[c * flip, -sn], [sn * flip, c]])
    centre = (lr.CROP - 1) / 2.0
    # The displacement is in crop px: the crop centre sits at q + a^-1 d.
    src_c = np.asarray(q, np.float64) + np.linalg.solve(a, d)
    t = np.array([centre, centre]) - a @ src_c
    m = np.hstack([a, t[:, None]])
    crop = cv2.warpAffine(patch, m, (lr.CROP, lr.CROP), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                          borderValue=(0, 0, 0))
    if strong:
        crop = aug.photometric(crop)
    p = a @ np.asarray(q, np.float64) + t
    return crop, p.astype(np.float32), float(np.hypot(*d))


def batch(samples):
    x = torch.from_numpy(np.stack([s[0] for s in samples]).astype(np.float32) / 255.0).permute(0, 3, 1, 2)
    return x.contiguous(), torch.from_numpy(np.stack([s[1] for s in samples]))


def evaluate(model, patches, points, idx, reference_width, seed=0):
    """Point error in px of a 1920-wide frame (crop px x 1920/reference_width
    at the reference scale), before (the displacement) and after."""
    model.eval()
    rng = np.random.default_rng(seed)
    scale = 1920.0 / reference_width
    before, after, refused = [], [], 0
    centre = (lr.CROP - 1) / 2.0
    with torch.no_grad():
        for i in idx:
            crop, p, dist = make_sample(patches[i], points[i], rng, None, reference_width, strong=False)
            cx, cy = lr.soft_argmax(model(torch.from_numpy(crop.astype(np.float32) / 255.0).permute(2, 0, 1)[None]))[0]
            before.append(dist * scale)
            if math.hypot(cx - centre, cy - centre) > lr.MAX_SHIFT:
                refused += 1
                after.append(dist * scale)  # the detector's point stands
            else:
                after.append(math.hypot(float(cx) - p[0], float(cy) - p[1]) * scale)
    model.train()
    return dict(frames=len(idx), before_mean_px=float(np.mean(before)), before_median_px=float(np.median(before)),
                after_mean_px=float(np.mean(after)), after_median_px=float(np.median(after)),
                after_p95_px=float(np.percentile(after, 95)), refused=refused)


def export_onnx(model, path, reference_width, extra):
    import onnx
    model.eval()
    torch.onnx.export(model, torch.zeros(1, 3, lr.CROP, lr.CROP), path, input_names=["crop"],
                      output_names=["logits"], opset_version=11, do_constant_folding=True)
    m = onnx.load(path)
    meta = {"lapose_format": "lapose-refiner-v1", "crop_size": str(lr.CROP),
            "reference_width": str(reference_width),
            "input_layout": "NCHW BGR, pixel/255, area-resized square ROI around point 1 (train/lapose_refiner.py)",
            "decoding": "soft-argmax over the whole crop", "max_shift_px": str(lr.MAX_SHIFT)}
    write_metadata(m, path, meta, extra)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", required=True, help="lapose dataset folder (repeatable)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--reference-width", type=int, default=960,
                    help="frame width at which one crop px is one frame px (the training frames' width)")
    ap.add_argument("--steps", type=int, default=15000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--val-every-seq", type=int, default=10, help="every N-th sequence is validation")
    ap.add_argument("--val-frames", type=int, default=600)
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--checkpoint-every", type=int, default=250)
    ap.add_argument("--log-every", type=int, default=100)
    add_init_argument(ap)
    add_stop_after_argument(ap)
    ap.add_argument("--export-only", action="store_true", help="export OUT/checkpoint.pt to OUT/model.onnx and stop")
    args = ap.parse_args()

    ld.keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.set_flush_denormal(True)  # a net without BatchNorm makes denormals; they cost up to 2x here
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    for d in args.data:
        if not os.path.isdir(d):
            raise SystemExit(f"--data {d}: no such folder (generate it with lapose generate)")
    patches, points, seqs = cut_patches(args.data, os.path.join(args.out, "patches.npz"), args.reference_width)
    val = (seqs % args.val_every_seq) == (args.val_every_seq - 1)
    train_idx, val_idx = np.where(~val)[0], np.where(val)[0]
    val_eval = val_idx[:: max(1, len(val_idx) // args.val_frames)]
    log(f"{len(train_idx)} training patches, {len(val_idx)} validation patches")

    model = lr.RefineNet().to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    warmup = min(200, args.steps // 10)
    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    step, log_rows, rng = resume(ckpt_path, model, opt, args.seed, "" if args.export_only else args.init)
    if args.export_only:
        if not os.path.exists(ckpt_path):
            raise SystemExit(f"--export-only: no checkpoint at {ckpt_path}")
        export_onnx(model, os.path.join(args.out, "model.onnx"), args.reference_width,
                    training_metadata(run_facts(args, ckpt_path), step))  # the run's seed and data
        log(f"exported {os.path.join(args.out, 'model.onnx')} from step {step}")
        return

    def checkpoint():
        save_checkpoint(ckpt_path, rng, model=model.state_dict(), optimizer=opt.state_dict(), step=step,
                        log=log_rows, args=vars(args))

    stop = stop_on_signal()
    aug = ld.Augmenter(rng, strong=True)
    model.train()
    t_start = time.time()
    acc = dict(loss=0.0, n=0)
    while step < args.steps and not stop_requested(stop, step, args.stop_after):
        for g in opt.param_groups:
            g["lr"] = cosine_lr(step, args.steps, args.lr, warmup)
        samples = [make_sample(patches[i], points[i], rng, aug, args.reference_width)
                   for i in rng.choice(train_idx, args.batch)]
        x, pts = batch(samples)
        # L1 in crop px on the decoded point itself (integral regression).
        loss = (lr.soft_argmax(model(x.to(memory_format=torch.channels_last))) - pts).abs().sum(1).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        acc["loss"] += float(loss)
        acc["n"] += 1
        if step % args.log_every == 0:
            row = dict(kind="train", step=step, time_s=time.time() - t_start,
                       lr=cosine_lr(step, args.steps, args.lr, warmup),
                       loss=acc["loss"] / acc["n"])
            log_rows.append(row)
            acc = dict(loss=0.0, n=0)
            log(f"step {step}/{args.steps} L1 {row['loss']:.4f} crop px, lr {row['lr']:.2e}, {row['time_s']:.0f} s")
        if step % args.eval_every == 0 or step == args.steps:
            v = evaluate(model, patches, points, val_eval, args.reference_width)
            log_rows.append(dict(kind="val", step=step, val_px=v["after_mean_px"]))
            log(f"validation @ {step}: point 1 {v['before_mean_px']:.2f} -> {v['after_mean_px']:.2f} px mean "
                f"(median {v['after_median_px']:.2f}, p95 {v['after_p95_px']:.2f}; 1920 wide), "
                f"refused {v['refused']}/{v['frames']}")
            plot_curves(log_rows, os.path.join(args.out, "curves.png"),
                        (("L1 (crop px)", "loss"),))
        if step % args.checkpoint_every == 0:
            checkpoint()
    checkpoint()
    write_train_log(os.path.join(args.out, "train_log.csv"), log_rows, ["kind", "step", "time_s", "lr", "loss", "val_px"])
    if stopped_early(stop, step, args.steps):
        return
    v = evaluate(model, patches, points, val_idx, args.reference_width)
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(v, f, indent=2)
    export_onnx(model, os.path.join(args.out, "model.onnx"), args.reference_width, training_metadata(args, step))
    log(f"exported {os.path.join(args.out, 'model.onnx')}; validation point 1 {v['before_mean_px']:.2f} -> "
        f"{v['after_mean_px']:.2f} px mean (1920 wide)")


if __name__ == "__main__":
    main()
