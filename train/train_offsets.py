#!/usr/bin/python3
"""Trains the detector's offset head (points 2-5 from point 1) on top of an
exported detector, and exports the detector with it as one ONNX file.

  /usr/bin/python3 train/train_offsets.py --detector models/lapose-detector.onnx \
      --data data/train-a --data data/train-b --cache runs/cache --out runs/offsets --steps 6000 --seed 17
  (resumes from runs/offsets/checkpoint.pt when it exists)

The detector's own weights stay as they are (read back from its ONNX file,
BatchNorm folded; lapose_detector.load_exported_backbone): its heatmaps,
mask and everything measured with them are unchanged, and only the head
(lapose_detector.OffsetHead) learns. Why a head on a frozen backbone and not
a retrained detector: the detector took 36-78 minutes to train on this
machine and its point 1 and mask are tuned and measured through the whole
pipeline; the head trains in a fraction of that without moving either.

Writes into --out: checkpoint.pt, train_log.csv, curves.png, model.onnx
(outputs heatmaps, mask, offsets; the detector's metadata plus
offset_unit_px and offset_stride), validation.json.
"""
import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_detector as ld  # noqa: E402
import train_detector as td  # noqa: E402

log = td.log


def offset_sample(caches, pick, pick_free, aug, rng):
    """make_sample, and which offsets are known: image, points (input px, all
    five under the augmentation's maps, also those it pushed out of view:
    an offset is geometry and holds beyond the frame's edge), point 1 in
    view, and the points present in the frame before augmentation."""
    picked = []

    def pick_recorded():
        picked.append(pick())
        return picked[-1]

    img, _, pts, pres = ld.make_sample(caches, pick_recorded, pick_free, aug, rng)
    ci, fi = picked[0]  # the one frame with its instrument (mosaics draw the others with pick_free)
    return img, pts, bool(pres[0]), caches[ci]["present"][fi] > 0


def batch(samples, jitter_px, rng):
    imgs = np.stack([s[0] for s in samples]).astype(np.float32) / 255.0
    x = torch.from_numpy(imgs).permute(0, 3, 1, 2).contiguous()
    pts = torch.from_numpy(np.stack([s[1] for s in samples]))
    use = torch.tensor([s[2] for s in samples], dtype=torch.bool)
    known = torch.from_numpy(np.stack([s[3] for s in samples]).astype(np.float32))
    at = pts[:, 0] + torch.from_numpy(rng.normal(0, jitter_px, (len(samples), 2)).astype(np.float32))
    return x, pts, use, known, at


def offset_loss(off_map, pts, use, known, at):
    """Smooth L1 (in OFFSET_UNIT_PX units) of the offsets read at point 1's
    (jittered) position against the true p_k - p_1, over known points of
    frames whose point 1 is in view."""
    if not bool(use.any()):
        return off_map.sum() * 0.0, 0.0
    pred = ld.sample_offsets(off_map[use], at[use])  # [n, 4, 2] input px
    true = pts[use][:, 1:] - pts[use][:, :1]
    w = known[use][:, 1:].unsqueeze(-1)
    err = F.smooth_l1_loss(pred / ld.OFFSET_UNIT_PX, true / ld.OFFSET_UNIT_PX, reduction="none", beta=0.05)
    px = ((pred - true).norm(dim=-1) * w[..., 0]).sum() / w.sum().clamp(min=1)
    return (err * w).sum() / w.sum().clamp(min=1), float(px)


def evaluate(model, caches, val_sets, max_frames, threshold):
    """Points 2-5 on un-augmented validation frames, in 1920-wide px: from
    the offsets at the decoded point 1, and the heatmaps' own for comparison."""
    model.eval()
    errs_off = [[] for _ in range(ld.NUM_POINTS - 1)]
    errs_heat = [[] for _ in range(ld.NUM_POINTS - 1)]
    with torch.no_grad():
        for x, pts, pres, to_1080 in td.validation_frames(caches, val_sets, max_frames):
            if not pres[0]:
                continue
            heat, _, off = model(x)
            dec = ld.decode(heat[0].numpy(), threshold)
            if dec[0][2] <= 0:
                continue
            pk = ld.decode_offsets(off[0].numpy(), dec[0][:2], [(d[0], d[1]) if d[2] > 0 else None for d in dec[1:]])
            for k in range(1, ld.NUM_POINTS):
                if not pres[k] or pk[k - 1] is None:
                    continue
                errs_off[k - 1].append(math.hypot(pk[k - 1][0] - pts[k, 0], pk[k - 1][1] - pts[k, 1]) * to_1080)
                if dec[k][2] > 0:
                    errs_heat[k - 1].append(math.hypot(dec[k][0] - pts[k, 0], dec[k][1] - pts[k, 1]) * to_1080)
    model.train()
    model.net.eval()

    def stats(errs):
        return dict(mean_px=[float(np.mean(e)) if e else float("nan") for e in errs],
                    median_px=[float(np.median(e)) if e else float("nan") for e in errs],
                    n=[len(e) for e in errs])
    return dict(offsets=stats(errs_off), heatmaps=stats(errs_heat),
                mean_px_all=float(np.mean(np.concatenate(errs_off))) if any(errs_off) else float("nan"))


def export(model, path, detector_path, step, args):
    import onnx
    model.eval()
    in_w, in_h = args.export_input
    torch.onnx.export(model, torch.zeros(1, 3, in_h, in_w), path, input_names=["image"],
                      output_names=["heatmaps", "mask", "offsets"], opset_version=11, do_constant_folding=True)
    src = onnx.load(detector_path)
    meta = {p.key: p.value for p in src.metadata_props}
    meta.update(input_width=str(in_w), input_height=str(in_h), offset_unit_px=str(ld.OFFSET_UNIT_PX),
                offset_stride=str(ld.OFFSET_STRIDE), offset_points="p2,p3,p4,p5")
    m = onnx.load(path)
    td.write_metadata(m, path, meta, dict(offset_training_steps=step, offset_training_seed=args.seed,
                                          offset_training_data=";".join(args.data),
                                          offset_backbone=os.path.basename(detector_path)))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    td.add_head_arguments(ap, steps=6000, head_width=96, seed=17)
    ap.add_argument("--jitter-px", type=float, default=1.0,
                    help="sigma of point 1's displacement where the offsets are read (input px)")
    args = ap.parse_args()

    dmeta = td.read_detector(args)
    threshold = float(dmeta.get("confidence_threshold", 0.3))

    run = td.start_head(args, dmeta, lambda net: ld.ShaftNetWithOffsets(net, ld.OffsetHead(net.channels, args.head_width)),
                        lambda m: m.offsets.parameters(), export)
    if run is None:  # --export-only
        return
    caches, val_sets, model, opt, warmup = run.caches, run.val_sets, run.model, run.opt, run.warmup
    ckpt_path, step, log_rows, rng, stop = run.ckpt_path, run.step, run.log_rows, run.rng, run.stop
    pick, pick_free, aug = run.pick, run.pick_free, run.aug

    def checkpoint():
        td.save_checkpoint(ckpt_path, rng, model=model.state_dict(), optimizer=opt.state_dict(), step=step,
                           log=log_rows, args=vars(args))

    t_start = time.time()
    acc = dict(loss=0.0, px=0.0, n=0)
    while step < args.steps and not stop["flag"]:
        for g in opt.param_groups:
            g["lr"] = td.cosine_lr(step, args.steps, args.lr, warmup)
        samples = [offset_sample(caches, pick, pick_free, aug, rng) for _ in range(args.batch)]
        x, pts, use, known, at = batch(samples, args.jitter_px, rng)
        x = x.to(memory_format=torch.channels_last)
        with torch.no_grad():
            heat, mask, feats = model.net.forward_features(x)
        off = model.offsets(heat, mask, feats)
        loss, px = offset_loss(off, pts, use, known, at)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        acc["loss"] += float(loss)
        acc["px"] += px
        acc["n"] += 1
        if step % args.log_every == 0:
            row = dict(kind="train", step=step, time_s=time.time() - t_start, lr=opt.param_groups[0]["lr"],
                       loss=acc["loss"] / acc["n"], px=acc["px"] / acc["n"])
            log_rows.append(row)
            acc = dict(loss=0.0, px=0.0, n=0)
            log(f"step {step}/{args.steps} loss {row['loss']:.4f} (mean {row['px']:.2f} input px) "
                f"lr {row['lr']:.2e}  {time.time() - t_start:.0f} s")
        if step % args.eval_every == 0 or step == args.steps:
            v = evaluate(model, caches, val_sets, args.val_frames, threshold)
            log_rows.append(dict(kind="val", step=step, val_px=v["mean_px_all"]))
            log(f"validation @ {step}: points 2-5 from offsets "
                + " / ".join(f"{e:.1f}" for e in v["offsets"]["mean_px"]) + " px mean (1920 wide), heatmaps "
                + " / ".join(f"{e:.1f}" for e in v["heatmaps"]["mean_px"]))
            td.plot_curves(log_rows, os.path.join(args.out, "curves.png"), (("loss", "loss"), ("input px", "px")))
        if step % args.checkpoint_every == 0:
            checkpoint()
    checkpoint()
    td.write_train_log(os.path.join(args.out, "train_log.csv"), log_rows,
                       ["kind", "step", "time_s", "lr", "loss", "px", "val_px"])
    td.plot_curves(log_rows, os.path.join(args.out, "curves.png"), (("loss", "loss"), ("input px", "px")))
    if stop["flag"]:
        log(f"stopped at step {step}; run the same command again to resume")
        sys.exit(130)
    v = evaluate(model, caches, val_sets, 10 ** 9, threshold)
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(v, f, indent=2)
    export(model, os.path.join(args.out, "model.onnx"), args.detector, step, args)
    log(f"exported {os.path.join(args.out, 'model.onnx')}; points 2-5 from offsets "
        + " / ".join(f"{e:.1f}" for e in v["offsets"]["mean_px"]) + " px mean")


if __name__ == "__main__":
    main()
