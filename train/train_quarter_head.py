#!/usr/bin/python3
"""Trains a /4 head (heatmaps and mask at a quarter of the input) for the
shipped detector's frozen backbone, and exports backbone + head as one ONNX
file that skips the /2 decoder stage.

  /usr/bin/python3 train/train_quarter_head.py --detector models/lapose-detector.onnx \
      --data data/train-a --data data/train-b --cache runs/cache --out runs/quarter --steps 4000 --seed 23
  (resumes from runs/quarter/checkpoint.pt when it exists)

Why: the /2 stage (upsampling, concatenation, two separable convolutions and
the output at 160x96) works on the largest feature maps (with this head in
its place the network takes 0.72-0.79x the time in OpenCV DNN), and what it
buys, heatmap cells of 2 input px, the refiner makes up for anyway (it places
point 1 from a crop of the full frame). Tried, not shipped: the pose is
worse with it (models/README.md, "Not good enough yet", Time). The backbone's weights
stay as they are (read back from the ONNX file, BatchNorm folded;
lapose_detector.load_exported_backbone); only lapose_detector.QuarterHead
learns, with the detector's own losses and augmentations at stride 4.

Writes into --out: checkpoint.pt, train_log.csv, curves.png, model.onnx
(the detector's metadata with stride 4), validation.json.
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_detector as ld  # noqa: E402
import train_detector as td  # noqa: E402

log = td.log
QUARTER_STRIDE = 4


def use_quarter_stride():
    """The label rendering, targets, losses and decoding of lapose_detector
    all read its STRIDE / OUT_W / OUT_H at call time."""
    ld.STRIDE = QUARTER_STRIDE
    ld.OUT_W, ld.OUT_H = ld.INPUT_W // ld.STRIDE, ld.INPUT_H // ld.STRIDE


def teacher_points(teacher, x, pts, pres, threshold, with_tip):
    """Points 2-5 (with_tip: all five) and their presence as the stride-2
    detector decodes them, where the frame shows the tool, with the /4
    heatmap targets for them; otherwise point 1 stays the truth."""
    with torch.no_grad():
        heat, _ = teacher(x)
    pts, pres = pts.clone(), pres.clone()
    for b in range(x.shape[0]):
        if not pres[b].any():
            continue
        for k, (u, v, conf) in enumerate(ld.decode(heat[b].numpy(), threshold, stride=2)):
            if k == 0 and not with_tip:
                continue
            pres[b, k] = conf > 0
            pts[b, k, 0], pts[b, k, 1] = u, v
    heat_t = torch.from_numpy(np.stack([ld.heatmap_targets(p.numpy(), q.numpy()) for p, q in zip(pts, pres)]))
    return pts, pres, heat_t


def export(model, path, detector_path, step, args):
    import onnx
    model.eval()
    in_w, in_h = args.export_input
    torch.onnx.export(model, torch.zeros(1, 3, in_h, in_w), path, input_names=["image"],
                      output_names=["heatmaps", "mask"], opset_version=11, do_constant_folding=True)
    meta = {p.key: p.value for p in onnx.load(detector_path).metadata_props}
    meta.update(input_width=str(in_w), input_height=str(in_h), stride=str(QUARTER_STRIDE),
                confidence_threshold=str(args.confidence_threshold or meta.get("confidence_threshold", "0.3")))
    td.write_metadata(onnx.load(path), path, meta,
                      dict(head_training_steps=step, head_training_seed=args.seed, head_training_data=";".join(args.data),
                           head_backbone=os.path.basename(detector_path), head="quarter (/4)",
                           backbone_lr_scale=args.backbone_lr_scale, fine_tuned_from=args.init or "none",
                           points_from_the_detector=args.distill))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    td.add_head_arguments(ap, steps=4000, head_width=32, seed=23)
    ap.add_argument("--confidence-threshold", type=float, default=0.0,
                    help="written into the export (0: the detector's)")
    ap.add_argument("--backbone-lr-scale", type=float, default=0.0,
                    help="train the backbone too, at this fraction of --lr (0: frozen, the default)")
    ap.add_argument("--distill", choices=("none", "2-5", "all"), default="none",
                    help="points learnt from the --detector's own heatmaps instead of the truth: points 2-5 (the "
                         "geometry was tuned on that detector's spacing) or all five")
    td.add_init_argument(ap)
    args = ap.parse_args()

    dmeta = td.read_detector(args, stride=2)
    threshold = args.confidence_threshold or float(dmeta.get("confidence_threshold", 0.3))
    use_quarter_stride()

    def trainable(m):
        if args.backbone_lr_scale <= 0:
            return m.head.parameters()
        for p in m.net.parameters():
            p.requires_grad_(True)
        return [dict(params=m.head.parameters()),
                dict(params=m.net.parameters(), lr_scale=args.backbone_lr_scale)]

    run = td.start_head(args, dmeta, lambda net: ld.ShaftNetQuarter(net, ld.QuarterHead(net.channels, args.head_width)),
                        trainable, export)
    if run is None:  # --export-only
        return
    caches, val_sets, model, opt, warmup = run.caches, run.val_sets, run.model, run.opt, run.warmup
    ckpt_path, step, log_rows, rng, stop = run.ckpt_path, run.step, run.log_rows, run.rng, run.stop
    pick, pick_free, aug = run.pick, run.pick_free, run.aug

    # The detector as exported, apart from the backbone being trained.
    teacher = None
    if args.distill != "none":
        teacher = td.frozen_backbone(args.detector, dmeta).eval().to(memory_format=torch.channels_last)

    def checkpoint():
        td.save_checkpoint(ckpt_path, rng, model=model.state_dict(), optimizer=opt.state_dict(), step=step,
                           log=log_rows, args=vars(args))

    t_start = time.time()
    keys = ("loss", "heat", "soft", "mask")
    acc = dict.fromkeys(keys, 0.0)
    acc["n"] = 0
    while step < args.steps and not stop["flag"]:
        for g in opt.param_groups:
            g["lr"] = td.cosine_lr(step, args.steps, args.lr, warmup) * g.get("lr_scale", 1.0)
        samples = [ld.make_sample(caches, pick, pick_free, aug, rng) for _ in range(args.batch)]
        x, labels, pts, pres, heat_t = td.batch_tensors(samples)
        x = x.to(memory_format=torch.channels_last)
        if teacher is not None:
            pts, pres, heat_t = teacher_points(teacher, x, pts, pres, threshold, args.distill == "all")
        with torch.set_grad_enabled(args.backbone_lr_scale > 0):
            f = model.net.forward_to_d4(x)
        heat, mask = model.head(f[-1], f[0])
        loss, l_heat, l_soft, l_mask = td.detector_losses(heat, mask, labels, pts, pres, heat_t)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        for k, v in zip(keys, (loss, l_heat, l_soft, l_mask)):
            acc[k] += float(v)
        acc["n"] += 1
        if step % args.log_every == 0:
            row = dict(kind="train", step=step, time_s=time.time() - t_start, lr=opt.param_groups[0]["lr"],
                       **{k: acc[k] / acc["n"] for k in keys})
            log_rows.append(row)
            acc = dict.fromkeys(keys, 0.0)
            acc["n"] = 0
            log(f"step {step}/{args.steps} loss {row['loss']:.4f} (heat {row['heat']:.4f} sub-cell {row['soft']:.4f} "
                f"mask {row['mask']:.4f}) lr {row['lr']:.2e}  {time.time() - t_start:.0f} s")
        if step % args.eval_every == 0 or step == args.steps:
            v = td.evaluate(model, caches, val_sets, args.val_frames, threshold)
            model.net.eval()
            log_rows.append(dict(kind="val", step=step, val_px=v["mean_px_all"], det=v["detection_rate"],
                                 fp=v["false_positive_rate"]))
            log(f"validation @ {step}: per point " + " ".join(f"{e:.2f}" for e in v["mean_px"])
                + f" px mean (1920 wide), detection {100 * v['detection_rate']:.1f} %, "
                f"false positives {100 * v['false_positive_rate']:.1f} %")
            td.plot_curves(log_rows, os.path.join(args.out, "curves.png"))
        if step % args.checkpoint_every == 0:
            checkpoint()
    checkpoint()
    td.write_train_log(os.path.join(args.out, "train_log.csv"), log_rows,
                       ["kind", "step", "time_s", "lr", "loss", "heat", "soft", "mask", "val_px", "det", "fp"])
    td.plot_curves(log_rows, os.path.join(args.out, "curves.png"))
    if stop["flag"]:
        log(f"stopped at step {step}; run the same command again to resume")
        sys.exit(130)
    v = td.evaluate(model, caches, val_sets, 10 ** 9, threshold)
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(v, f, indent=2)
    export(model, os.path.join(args.out, "model.onnx"), args.detector, step, args)
    log(f"exported {os.path.join(args.out, 'model.onnx')}; validation point 1 {v['mean_px'][0]:.2f} px, "
        f"detection {100 * v['detection_rate']:.1f} %")


if __name__ == "__main__":
    main()
