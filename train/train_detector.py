#!/usr/bin/python3
"""Trains the lapose pixel detector on lapose datasets and exports it to ONNX.

  /usr/bin/python3 train/train_detector.py --data data/train-a --data data/train-b \
      --out runs/detector --steps 12000 --seed 7
  (resumes from runs/detector/checkpoint.pt when it exists)

Writes into --out: checkpoint.pt (every --checkpoint-every steps and at the
end; training resumes from it), train_log.csv, curves.png (loss and
validation pixel error), model.onnx (with metadata), validation.json.
The end-to-end recipe (data, training, export, evaluation) is
scripts/train-detector.sh; docs/detector.md explains the choices.
"""
import argparse
import csv
import json
import math
import os
import signal
import sys
import time
import types

import cv2
import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_detector as ld  # noqa: E402


def log(msg):
    print(time.strftime("%H:%M:%S"), msg, flush=True)


def split_frames(cache, val_every):
    """Validation = every val_every-th sequence, so that no validation frame
    has a near-duplicate neighbour in training."""
    seq = np.array(cache["meta"]["sequence"])
    val = (seq % val_every) == (val_every - 1)
    free = cache["present"].sum(1) == 0
    labels_any = None  # tool-free = no points present (labels may be absent too)
    del labels_any
    return np.where(~val)[0], np.where(val)[0], np.where(~val & free)[0]


def frame_pickers(train_sets, free_sets, rng):
    """(pick, pick_free) for make_sample: a training frame of any set (sets
    weighted by their size), and a tool-free one (None when a set has none)."""
    weights = np.array([len(t) for t in train_sets], np.float64)
    weights /= weights.sum()

    def pick():
        ci = int(rng.choice(len(train_sets), p=weights))
        return ci, int(rng.choice(train_sets[ci]))

    def pick_free():
        ci = int(rng.integers(0, len(free_sets)))
        return ci, int(rng.choice(free_sets[ci]))

    return pick, (pick_free if all(len(f) for f in free_sets) else None)


def batch_tensors(samples, along_sigma_growth_cells=0.0):
    imgs = np.stack([s[0] for s in samples]).astype(np.float32) / 255.0
    x = torch.from_numpy(imgs).permute(0, 3, 1, 2).contiguous()
    labels = torch.from_numpy(np.stack([s[1] for s in samples]).astype(np.int64))
    pts = torch.from_numpy(np.stack([s[2] for s in samples]).astype(np.float32))
    pres = torch.from_numpy(np.stack([s[3] for s in samples]).astype(np.uint8))
    heat = torch.from_numpy(np.stack([ld.heatmap_targets(s[2], s[3], along_sigma_growth_cells) for s in samples]))
    return x, labels, pts, pres, heat


def validation_frames(caches, val_sets, max_frames):
    """Up to max_frames un-augmented validation frames, spread evenly over
    each set: (x [1, 3, H, W], points in input px, present, to_1080: input
    px -> px of a 1920-wide frame, the paper's Table 2 unit)."""
    aug = ld.Augmenter(np.random.default_rng(0), strong=False)
    for ci, idx in enumerate(val_sets):
        cache = caches[ci]
        ch, cw = cache["images"].shape[1:3]
        to_1080 = 1920.0 / (cw * min(ld.INPUT_W / cw, ld.INPUT_H / ch))
        step = max(1, len(idx) // max(1, max_frames // len(val_sets)))
        for i in idx[::step]:
            img, _, pts, pres = ld.render_sample(cache, i, aug)
            yield torch.from_numpy(img.astype(np.float32) / 255.0).permute(2, 0, 1)[None], pts, pres, to_1080


def evaluate(model, caches, val_sets, max_frames, threshold=0.3):
    """Pixel error of the decoded points on un-augmented validation frames, in
    1920-wide pixels (the paper's Table 2 unit), and detection rates."""
    model.eval()
    errs = [[] for _ in range(ld.NUM_POINTS)]
    detected = frames_with_tool = false_pos = frames_free = 0
    with torch.no_grad():
        for x, pts, pres, to_1080 in validation_frames(caches, val_sets, max_frames):
            heat, _ = model(x)
            dec = ld.decode(heat[0].numpy(), threshold)
            found = sum(1 for d in dec if d[2] > 0)
            if pres.sum() >= 2:
                frames_with_tool += 1
                detected += found >= 2
            elif pres.sum() == 0:
                frames_free += 1
                false_pos += found > 0
            for k in range(ld.NUM_POINTS):
                if pres[k] and dec[k][2] > 0:
                    errs[k].append(math.hypot(dec[k][0] - pts[k, 0], dec[k][1] - pts[k, 1]) * to_1080)
    model.train()
    mean = [float(np.mean(e)) if e else float("nan") for e in errs]
    med = [float(np.median(e)) if e else float("nan") for e in errs]
    return dict(mean_px=mean, median_px=med, mean_px_all=float(np.mean(np.concatenate(errs))) if any(errs) else float("nan"),
                detection_rate=detected / max(1, frames_with_tool),
                false_positive_rate=false_pos / max(1, frames_free), frames_with_tool=frames_with_tool,
                frames_free=frames_free)


DETECTOR_SERIES = (("loss", "loss"), ("heatmap", "heat"), ("sub-cell L1", "soft"), ("mask", "mask"))


def plot_curves(log_rows, path, train_series=DETECTOR_SERIES):
    """Loss and validation error over steps, drawn with OpenCV (no plotting
    library in Debian's base Python). train_series: (label, log key) pairs."""
    w, h, pad = 900, 360, 50
    img = np.full((h * 2, w, 3), 255, np.uint8)

    def panel(y0, series, title, logy):
        cv2.putText(img, title, (pad, y0 + 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        pts_all = [(x, y) for _, _, s in series for x, y in s if y == y and y > 0]
        if len(pts_all) < 2:
            return
        xs = [p[0] for p in pts_all]
        ys = [math.log10(p[1]) if logy else p[1] for p in pts_all]
        x0, x1, ya, yb = min(xs), max(xs), min(ys), max(ys)
        if x1 == x0:
            x1 = x0 + 1
        if yb == ya:
            yb = ya + 1
        cv2.rectangle(img, (pad, y0 + pad), (w - pad, y0 + h - pad), (0, 0, 0), 1)
        for frac in (0, 0.5, 1):
            v = ya + frac * (yb - ya)
            lab = f"{10 ** v:.3g}" if logy else f"{v:.3g}"
            yy = int(y0 + h - pad - frac * (h - 2 * pad))
            cv2.putText(img, lab, (2, yy + 4), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (80, 80, 80), 1, cv2.LINE_AA)
        cv2.putText(img, f"step {x0:.0f}..{x1:.0f}", (w - 220, y0 + h - 15), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (80, 80, 80), 1, cv2.LINE_AA)
        for li, (name, color, s) in enumerate(series):
            prev = None
            for x, y in s:
                if not (y == y and y > 0):
                    continue
                yv = math.log10(y) if logy else y
                p = (int(pad + (x - x0) / (x1 - x0) * (w - 2 * pad)),
                     int(y0 + h - pad - (yv - ya) / (yb - ya) * (h - 2 * pad)))
                if prev:
                    cv2.line(img, prev, p, color, 2, cv2.LINE_AA)
                prev = p
            cv2.putText(img, name, (w - 220, y0 + 40 + 18 * li), cv2.FONT_HERSHEY_SIMPLEX, 0.5, color, 1,
                        cv2.LINE_AA)

    tr = [r for r in log_rows if r["kind"] == "train"]
    va = [r for r in log_rows if r["kind"] == "val"]
    colors = [(200, 60, 0), (0, 140, 0), (0, 0, 200), (150, 0, 150)]
    panel(0, [(label, colors[i % len(colors)], [(r["step"], r[key]) for r in tr])
              for i, (label, key) in enumerate(train_series)], "training loss (log)", True)
    panel(h, [("val mean px (1920 wide)", (0, 0, 200), [(r["step"], r["val_px"]) for r in va])],
          "validation pixel error (log)", True)
    cv2.imwrite(path, img)


def cosine_lr(step, steps, lr, warmup):
    """Linear warm-up, then cosine decay to 0 at `steps`."""
    if step < warmup:
        return lr * (step + 1) / warmup
    return lr * 0.5 * (1 + math.cos(math.pi * (step - warmup) / max(1, steps - warmup)))


def stop_on_signal():
    """SIGINT/SIGTERM set the returned flag instead of killing the run, so the
    training loop can save its checkpoint and stop cleanly."""
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True
        log("interrupt: saving checkpoint and stopping (run again to resume)")

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    return stop


def save_checkpoint(path, rng=None, **state):
    """With `rng` (the run's augmentation stream), the checkpoint also holds
    its state and PyTorch's, so that a resumed run draws exactly what the
    uninterrupted run would have: stopped and resumed, it gives the same
    weights bit for bit (train/smoke_test.sh checks it)."""
    if rng is not None:
        state.update(numpy_rng=rng.bit_generator.state, torch_rng=torch.get_rng_state())
    tmp = path + ".tmp"
    torch.save(state, tmp)
    os.replace(tmp, path)  # atomic: an interrupt never leaves half a checkpoint


def resume(ckpt_path, model, opt, seed, init=""):
    """(step, log rows, rng): restored from ckpt_path when it exists, the
    augmentation stream included where the checkpoint holds it (then the run
    goes on as if never stopped; checkpoints written before that held no
    random state: a fresh stream, reproducible per resume point); else the
    start of a run, from the weights of checkpoint `init` when given
    (fine-tuning: fresh optimizer and schedule)."""
    if not os.path.exists(ckpt_path):
        if init:  # add_init_argument has checked that it exists
            ck = torch.load(init, map_location="cpu")
            try:
                model.load_state_dict(ck["model"])
            except RuntimeError as e:
                raise SystemExit(f"--init {init}: its weights do not fit this network: {e}")
            log(f"fine-tuning from {init} (its step {ck.get('step')})")
        return 0, [], np.random.default_rng(seed)
    ck = torch.load(ckpt_path)
    model.load_state_dict(ck["model"])
    opt.load_state_dict(ck["optimizer"])
    step = ck["step"]
    if "numpy_rng" in ck:
        rng = np.random.default_rng()
        rng.bit_generator.state = ck["numpy_rng"]
        torch.set_rng_state(ck["torch_rng"])
        log(f"resumed from {ckpt_path} at step {step}, its random state restored")
        return step, ck.get("log", []), rng
    torch.manual_seed(seed + step)
    log(f"resumed from {ckpt_path} at step {step} (an older checkpoint without random state: "
        "a fresh augmentation stream, so not the uninterrupted run's weights)")
    return step, ck.get("log", []), np.random.default_rng([seed, step])


def add_stop_after_argument(ap):
    """--stop-after STEP for the trainers: checkpoint at that step and exit
    (0) as an interrupt would, e.g. to split a long run over sessions; the
    same command without it resumes and gives the uninterrupted run's model."""
    ap.add_argument("--stop-after", type=int, default=0, metavar="STEP",
                    help="stop at this step with a checkpoint (0: run to --steps); run again to resume")


def stop_requested(stop, step, stop_after):
    """The loop's exit test besides --steps: an interrupt, or --stop-after."""
    return stop["flag"] or (stop_after > 0 and step >= stop_after)


def stopped_early(stop, step, steps):
    """After the loop and its last checkpoint: an interrupt exits 130; a
    --stop-after stop returns True (the caller returns, exit 0); a run that
    reached --steps returns False (validate and export)."""
    if stop["flag"]:
        log(f"stopped at step {step}; run the same command again to resume")
        sys.exit(130)
    if step < steps:
        log(f"stopped at step {step} (--stop-after); run the same command without it to resume")
        return True
    return False


def add_init_argument(ap):
    """--init CHECKPOINT for both trainers; a missing file is refused while
    the arguments are parsed, before any data are read."""
    def existing(path):
        if path and not os.path.exists(path):  # argparse passes the default "" through here too
            raise argparse.ArgumentTypeError(f"{path}: no such checkpoint")
        return path
    ap.add_argument("--init", default="", type=existing,
                    help="start a new run from this checkpoint's weights (fine-tuning: fresh optimizer and "
                         "schedule; ignored when OUT already has a checkpoint to resume)")


def run_facts(args, ckpt_path):
    """The arguments the checkpoint's run was trained with (saved in it as
    `args`) over `args`, for an --export-only export's metadata. Why: the
    export command need not repeat the training's flags, and its defaults
    are not the run's (scripts/train-detector.sh passes no --seed to its
    export, and a seed-10 run's model said training_seed 7)."""
    ck = torch.load(ckpt_path, map_location="cpu")
    facts = dict(vars(args))
    facts.update(ck.get("args") or {})
    return types.SimpleNamespace(**facts)


def training_metadata(args, step, **more):
    """The training facts both trainers write into an exported model."""
    return dict(training_steps=step, training_seed=args.seed, training_data=";".join(args.data),
                fine_tuned_from=args.init or "none", **more)


def write_train_log(path, rows, keys):
    with open(path, "w", newline="") as f:
        wr = csv.DictWriter(f, keys)
        wr.writeheader()
        for r in rows:
            wr.writerow({k: r.get(k, "") for k in keys})


def export_onnx(model, path, point_spacing_mm, extra, threshold=0.3, input_size=None):
    """input_size (w, h): the input the C++ path runs the network at (its
    metadata); the network is fully convolutional, so this may differ from
    the size it was trained at (recorded as training_input)."""
    import onnx
    model.eval()
    model = model.to(memory_format=torch.contiguous_format)
    in_w, in_h = input_size or (ld.INPUT_W, ld.INPUT_H)
    x = torch.zeros(1, 3, in_h, in_w)
    torch.onnx.export(model, x, path, input_names=["image"], output_names=["heatmaps", "mask"], opset_version=11,
                      do_constant_folding=True)
    m = onnx.load(path)
    meta = {
        "lapose_format": "lapose-heatmap-v1",
        "input_width": str(in_w), "input_height": str(in_h), "training_input": f"{ld.INPUT_W}x{ld.INPUT_H}",
        "input_layout": "NCHW BGR, pixel/255, letterboxed at the top-left, zero padding",
        "stride": str(ld.STRIDE), "classes": ",".join(ld.CLASSES), "mask_channels": ",".join(ld.MASK_CHANNELS),
        "point_spacing_mm": str(point_spacing_mm), "softargmax_radius": str(ld.SOFTARGMAX_RADIUS),
        "confidence_threshold": str(threshold),
    }
    write_metadata(m, path, meta, extra)


def write_metadata(m, path, meta, extra):
    """Adds meta + extra (stringified) to ONNX model m's metadata_props,
    checks it and saves it to path (the C++ side reads them, ReadOnnxMetadata)."""
    import onnx
    meta = dict(meta, **{k: str(v) for k, v in extra.items()})
    for k, v in meta.items():
        e = m.metadata_props.add()
        e.key, e.value = k, v
    onnx.checker.check_model(m)
    onnx.save(m, path)


def prepare_run(args):
    """The set-up the detector and its head trainers share: threads, seed,
    the output folder, each --data set's cache, and its split into
    (caches, training, validation, tool-free training frames)."""
    ld.keep_freed_memory()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    cache_root = args.cache or os.path.join(args.out, "cache")
    caches = []
    for d in args.data:
        if not os.path.isdir(d):
            raise SystemExit(f"--data {d}: no such folder (generate it with lapose generate)")
        caches.append(ld.build_cache(d, os.path.join(cache_root, os.path.basename(os.path.normpath(d))), log))
    splits = [split_frames(c, args.val_every_seq) for c in caches]
    return caches, [s[0] for s in splits], [s[1] for s in splits], [s[2] for s in splits]


def frozen_backbone(detector_path, meta):
    """An exported detector read back (BatchNorm folded) with its weights
    fixed, for the heads trained on top of it."""
    net = ld.load_exported_backbone(detector_path, float(meta.get("width_multiplier", 1.0)))
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def add_head_arguments(ap, steps, head_width, seed):
    """The arguments the head trainers (train_offsets.py,
    train_quarter_head.py) share; each adds its own."""
    ap.add_argument("--detector", required=True, help="exported detector (ONNX) whose backbone the head reads")
    ap.add_argument("--data", action="append", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--cache", default="")
    ap.add_argument("--steps", type=int, default=steps)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--head-width", type=int, default=head_width)
    ap.add_argument("--seed", type=int, default=seed)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--val-every-seq", type=int, default=10)
    ap.add_argument("--val-frames", type=int, default=300)
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--checkpoint-every", type=int, default=250)
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--export-only", action="store_true")
    ap.add_argument("--export-input", type=int, nargs=2, metavar=("W", "H"), default=None,
                    help="input size written into the export (default: the detector's)")


def read_detector(args, stride=None):
    """The --detector's metadata, refused unless it is a lapose heatmap
    detector (of `stride`, when given); --export-input defaults to its input."""
    import onnx
    if not os.path.exists(args.detector):
        raise SystemExit(f"--detector {args.detector}: no such file")
    meta = {p.key: p.value for p in onnx.load(args.detector).metadata_props}
    if meta.get("lapose_format") != "lapose-heatmap-v1" or (stride and meta.get("stride") != str(stride)):
        raise SystemExit(f"--detector {args.detector}: not a lapose heatmap detector"
                         + (f" with stride {stride}" if stride else ""))
    if args.export_input is None:
        args.export_input = (int(meta["input_width"]), int(meta["input_height"]))
    return meta


def start_head(args, dmeta, build, trainable, export):
    """Sets up a trainer of a head on an exported detector's backbone
    (--detector, its metadata dmeta; frozen unless trainable hands its
    parameters to the optimiser too): the data (prepare_run), the model
    build(backbone), an optimiser over trainable(model) (parameters or
    parameter groups; a group's "lr_scale" scales the schedule), the frame
    sampler, all resumed from OUT/checkpoint.pt (or started from --init).
    With --export-only it exports that checkpoint instead and returns None;
    otherwise a namespace of caches, val_sets, model, opt, warmup,
    ckpt_path, step, log_rows, rng, pick, pick_free, aug, stop (the signal
    flag)."""
    caches, train_sets, val_sets, free_sets = prepare_run(args)
    model = build(frozen_backbone(args.detector, dmeta)).to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(trainable(model), lr=args.lr, weight_decay=1e-4)
    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    step, log_rows, rng = resume(ckpt_path, model, opt, args.seed, getattr(args, "init", ""))
    if args.export_only:
        if not os.path.exists(ckpt_path):
            raise SystemExit(f"--export-only: no checkpoint at {ckpt_path}")
        # The run's own seed, data and head flags; this command's export size
        # and threshold.
        run = run_facts(args, ckpt_path)
        run.export_input, run.confidence_threshold = args.export_input, getattr(args, "confidence_threshold", None)
        export(model, os.path.join(args.out, "model.onnx"), args.detector, step, run)
        log(f"exported {os.path.join(args.out, 'model.onnx')} from step {step}")
        return None
    pick, pick_free, aug = sampler(train_sets, free_sets, rng)
    model.train()
    model.net.eval()  # the backbone has no dropout or BatchNorm (folded), but keep it explicit
    return types.SimpleNamespace(caches=caches, val_sets=val_sets, model=model, opt=opt,
                                 warmup=min(200, args.steps // 10), ckpt_path=ckpt_path, step=step,
                                 log_rows=log_rows, rng=rng, pick=pick, pick_free=pick_free, aug=aug,
                                 stop=stop_on_signal())


def sampler(train_sets, free_sets, rng):
    """(pick, pick_free, augmenter): what make_sample draws training frames with."""
    pick, pick_free = frame_pickers(train_sets, free_sets, rng)
    return pick, pick_free, ld.Augmenter(rng, strong=True)


def detector_losses(heat, mask, labels, pts, pres, heat_t):
    """(total, heatmap focal, sub-cell soft-argmax, mask) losses."""
    l_heat = ld.focal_heatmap_loss(heat, heat_t)
    l_soft = ld.softargmax_loss(heat, pts, pres)
    l_mask = ld.mask_loss(mask, labels)
    return l_heat + l_soft + l_mask, l_heat, l_soft, l_mask


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", required=True, help="lapose dataset folder (repeatable)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--cache", default="", help="cache folder (default OUT/cache)")
    ap.add_argument("--steps", type=int, default=12000)
    ap.add_argument("--batch", type=int, default=24)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--width", type=float, default=1.0, help="channel width multiplier")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--val-every-seq", type=int, default=10, help="every N-th sequence is validation")
    ap.add_argument("--val-frames", type=int, default=300)
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--checkpoint-every", type=int, default=200)
    ap.add_argument("--log-every", type=int, default=50)
    ap.add_argument("--confidence-threshold", type=float, default=0.3,
                    help="default point threshold written into the model (choose it on tool-free frames)")
    add_init_argument(ap)
    ap.add_argument("--along-sigma-growth", type=float, default=0.0, metavar="CELLS",
                    help="stretch point k's target Gaussian along the shaft by k*CELLS output cells (0: round; "
                         "lapose_detector.heatmap_targets)")
    ap.add_argument("--min-val-detection", type=float, default=0.0, metavar="FRAC",
                    help="exit 3 after the export when the final validation finds >= 2 points on fewer than this "
                         "fraction of the frames with a tool (0: no check); scripts/train-detector.sh uses 0.3")
    add_stop_after_argument(ap)
    ap.add_argument("--export-only", action="store_true",
                    help="export OUT/checkpoint.pt to OUT/model.onnx (e.g. mid-training) and stop")
    ap.add_argument("--export-input", type=int, nargs=2, metavar=("W", "H"), default=None,
                    help="input size written into the exported model (multiples of 16; default: the training size)")
    args = ap.parse_args()

    caches, train_sets, val_sets, free_sets = prepare_run(args)
    spacing = caches[0]["meta"]["point_spacing_mm"]
    for c, d in zip(caches, args.data):
        if abs(c["meta"]["point_spacing_mm"] - spacing) > 1e-9:
            raise SystemExit(f"{d}: point spacing {c['meta']['point_spacing_mm']} mm differs from {spacing} mm")
    n_train = sum(len(t) for t in train_sets)
    log(f"{n_train} training frames, {sum(len(v) for v in val_sets)} validation frames, "
        f"{sum(len(f) for f in free_sets)} tool-free training frames")

    # channels_last: oneDNN's depthwise convolutions are ~3.5x faster in
    # NHWC on this CPU (measured: 0.23 -> 0.066 s per sample, fwd + bwd).
    model = ld.ShaftNet(args.width).to(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    warmup = min(300, args.steps // 10)

    def lr_at(step):
        return cosine_lr(step, args.steps, args.lr, warmup)

    def export_metadata(step, run=args):
        return training_metadata(run, step, width_multiplier=run.width,
                                 along_sigma_growth_cells=run.along_sigma_growth)

    ckpt_path = os.path.join(args.out, "checkpoint.pt")
    step, log_rows, rng = resume(ckpt_path, model, opt, args.seed, "" if args.export_only else args.init)

    if args.export_only:
        if not os.path.exists(ckpt_path):
            raise SystemExit(f"--export-only: no checkpoint at {ckpt_path}")
        export_onnx(model, os.path.join(args.out, "model.onnx"), spacing,
                    export_metadata(step, run_facts(args, ckpt_path)), args.confidence_threshold, args.export_input)
        log(f"exported {os.path.join(args.out, 'model.onnx')} from step {step}")
        return

    def checkpoint():
        save_checkpoint(ckpt_path, rng, model=model.state_dict(), optimizer=opt.state_dict(), step=step,
                        log=log_rows, args=vars(args))

    stop = stop_on_signal()

    pick, pick_free, aug = sampler(train_sets, free_sets, rng)
    model.train()
    t_start = time.time()
    acc = dict(loss=0.0, heat=0.0, soft=0.0, mask=0.0, n=0)
    while step < args.steps and not stop_requested(stop, step, args.stop_after):
        for g in opt.param_groups:
            g["lr"] = lr_at(step)
        samples = [ld.make_sample(caches, pick, pick_free, aug, rng) for _ in range(args.batch)]
        x, labels, pts, pres, heat_t = batch_tensors(samples, args.along_sigma_growth)
        x = x.to(memory_format=torch.channels_last)
        heat, mask = model(x)
        loss, l_heat, l_soft, l_mask = detector_losses(heat, mask, labels, pts, pres, heat_t)
        opt.zero_grad()
        loss.backward()
        opt.step()
        step += 1
        for k, v in (("loss", loss), ("heat", l_heat), ("soft", l_soft), ("mask", l_mask)):
            acc[k] += float(v)
        acc["n"] += 1
        if step % args.log_every == 0:
            row = dict(kind="train", step=step, time_s=time.time() - t_start, lr=lr_at(step),
                       **{k: acc[k] / acc["n"] for k in ("loss", "heat", "soft", "mask")})
            log_rows.append(row)
            acc = dict(loss=0.0, heat=0.0, soft=0.0, mask=0.0, n=0)
            rate = args.log_every * args.batch / max(1e-9, time.time() - t_start) if step == args.log_every else None
            log(f"step {step}/{args.steps} loss {row['loss']:.4f} (heat {row['heat']:.4f} sub-cell "
                f"{row['soft']:.4f} mask {row['mask']:.4f}) lr {row['lr']:.2e}"
                + (f"  {rate:.1f} samples/s" if rate else ""))
        if step % args.eval_every == 0 or step == args.steps:
            v = evaluate(model, caches, val_sets, args.val_frames)
            log_rows.append(dict(kind="val", step=step, val_px=v["mean_px_all"], det=v["detection_rate"],
                                 fp=v["false_positive_rate"]))
            log(f"validation @ {step}: mean {v['mean_px_all']:.2f} px (1920 wide), per point "
                + " ".join(f"{e:.2f}" for e in v["mean_px"])
                + f", detection {100 * v['detection_rate']:.1f} %, false positives {100 * v['false_positive_rate']:.1f} %")
            plot_curves(log_rows, os.path.join(args.out, "curves.png"))
        if step % args.checkpoint_every == 0:
            checkpoint()
    checkpoint()
    write_train_log(os.path.join(args.out, "train_log.csv"), log_rows,
                    ["kind", "step", "time_s", "lr", "loss", "heat", "soft", "mask", "val_px", "det", "fp"])
    plot_curves(log_rows, os.path.join(args.out, "curves.png"))
    if stopped_early(stop, step, args.steps):
        return
    v = evaluate(model, caches, val_sets, 10 ** 9)
    with open(os.path.join(args.out, "validation.json"), "w") as f:
        json.dump(v, f, indent=2)
    export_onnx(model, os.path.join(args.out, "model.onnx"), spacing, export_metadata(step),
                args.confidence_threshold, args.export_input)
    log(f"exported {os.path.join(args.out, 'model.onnx')}; validation mean {v['mean_px_all']:.2f} px, "
        f"detection {100 * v['detection_rate']:.1f} %")
    # Why a check: the recipe's outcome depends on the seed, and a seed can
    # give a network whose points 2-5 stay below the threshold (seed 8 of the
    # shipped recipe: validation detection 2.2 % against 58.5 % for seed 7,
    # and through the pipeline the unseen scope's depth 1.59 mm against
    # 0.35; models/README.md). The files stay for a look; the exit stops a
    # script before it installs them, and OUT/guard_failed tells
    # train/select_detector.py to leave the run out.
    guard_mark = os.path.join(args.out, "guard_failed")
    if v["detection_rate"] < args.min_val_detection:
        msg = (f"validation detection {100 * v['detection_rate']:.1f} % is under --min-val-detection "
               f"{100 * args.min_val_detection:.0f} %: this run's points 2-5 did not train; not for shipping "
               f"(try another --seed; the run is kept in {args.out})")
        with open(guard_mark, "w") as f:
            f.write(msg + "\n")
        log(msg)
        sys.exit(3)
    if os.path.exists(guard_mark):
        os.remove(guard_mark)


if __name__ == "__main__":
    main()
