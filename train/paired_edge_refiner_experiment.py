#!/usr/bin/python3
"""Experiment, not a shipped path: does an edge refiner that also sees the
shaft's opposite side lean less per scene?

The shipped edge refiner places each side of the edge pair from a strip cut
across that side alone. Its lean, averaged per sequence (one scene), is what
biases a sequence's depth (models/README.md, "Not good enough yet": r = 0.88
against the pipeline's width error at the tip), and two trainings of the
recipe share it. Where one side's silhouette is ambiguous (a dark limb against
a dark or blurred surround), the other side shows how the scene lights this
shaft. This trains two networks of the edge refiner's form on the same strips,
the same augmentations and the same seed: `single` (a side's own 16x48 strip)
and `paired` (the opposite side's strip, cut at the same distance along the
shaft, beside it: 16x96), and prints, for each --test set, the offset error
of strips cut across the true silhouette (displaced up to 3 px) and its mean
per sequence, with that mean's RMS over the sequences: the figure that
predicts the per-scene depth bias. The recipe's trainer has the paired mode
itself (train_edge_refiner.py --paired); this keeps the like-for-like test.

  /usr/bin/python3 train/paired_edge_refiner_experiment.py --mode paired --out runs/pair-exp/paired \\
      --data data/train-edges --data data/train-edges-variety --data data/train-edges-640up \\
      --data data/train-edges-960up --data data/train-edges-fast \\
      --test data/detector-test --test data/detector-test-s9011 --test data/detector-test-s9021 \\
      --test data/detector-test-s9031 --cache runs/pair-exp/cache --steps 8000
  (then the same with --mode single --out runs/pair-exp/single; 11 and 7 min here,
  one thread each, after cutting the strips once, about 5 min)

Writes OUT.pt (weights) and OUT.json (the test figures).
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import lapose_edge_refiner as le  # noqa: E402
import train_edge_refiner as te  # noqa: E402


def network_input(own, other, paired):
    return le.pair_input(own, other) if paired else own


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mode", choices=("paired", "single"), required=True)
    ap.add_argument("--data", action="append", required=True, help="training set (repeatable)")
    ap.add_argument("--test", action="append", required=True, help="test set (repeatable)")
    ap.add_argument("--out", required=True, help="OUT.pt and OUT.json are written")
    ap.add_argument("--cache", required=True, help="folder for the cut strips (shared by both modes)")
    ap.add_argument("--steps", type=int, default=8000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--per-frame", type=int, default=8, help="axial samples per training frame (two strips each)")
    ap.add_argument("--val-every-seq", type=int, default=10)
    ap.add_argument("--seed", type=int, default=13)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    paired = a.mode == "paired"
    for d in a.data + a.test:
        if not os.path.isdir(d):
            raise SystemExit(f"{d}: no such folder (generate it with lapose generate)")
    os.makedirs(a.cache, exist_ok=True)
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    parts = [te.cut_strip_pairs(d, os.path.join(a.cache, f"train-{i}-{os.path.basename(os.path.normpath(d))}.npz"),
                       a.per_frame, a.seed + i, 20.0) for i, d in enumerate(a.data)]
    own = np.concatenate([p[0] for p in parts])
    other = np.concatenate([p[1] for p in parts])
    off = np.concatenate([p[2] for p in parts])
    seq = np.concatenate([p[3] + 100000 * i for i, p in enumerate(parts)])
    train_idx = np.where(seq % a.val_every_seq != a.val_every_seq - 1)[0]
    te.log(f"{a.mode}: {len(train_idx)} training strips")
    model = le.EdgeNet(2 * le.STRIP_ACROSS if paired else le.STRIP_ACROSS)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=1e-4)
    t0 = time.time()
    for step in range(a.steps):
        for g in opt.param_groups:
            g["lr"] = te.cosine_lr(step, a.steps, 1e-3, min(200, a.steps // 10))
        pick = rng.choice(train_idx, a.batch)
        o = te.motion_blur(own[pick], rng, 0.3, 16)
        t = te.motion_blur(other[pick], rng, 0.3, 16)
        x = le.to_tensor(te.augment(network_input(o, t, paired), rng))  # one gain, cast and flip for both halves
        res = model(x)
        log_b = res[:, 1].clamp(-4, 4)
        l1 = (res[:, 0] - torch.from_numpy(off[pick])).abs()
        loss = (l1 * torch.exp(-log_b) + log_b).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if (step + 1) % 500 == 0 or step + 1 == a.steps:
            te.log(f"{a.mode} step {step + 1}/{a.steps} L1 {float(l1.mean()):.3f} px, {time.time() - t0:.0f} s")
    torch.save(model.state_dict(), a.out + ".pt")
    model.eval()
    rep = dict(mode=a.mode, steps=a.steps, seed=a.seed, tests={})
    for d in a.test:
        o, t, f, s = te.cut_strip_pairs(d, os.path.join(a.cache, f"test-{os.path.basename(os.path.normpath(d))}.npz"), 4, 99,
                               3.0)
        with torch.no_grad():
            p = torch.cat([model(le.to_tensor(network_input(o[i:i + 1024], t[i:i + 1024], paired)))[:, 0]
                           for i in range(0, len(o), 1024)]).numpy()
        e = p - f
        m = np.array([e[s == q].mean() for q in np.unique(s)])
        r = dict(strips=int(len(e)), mean_px=float(e.mean()), mean_abs_px=float(np.abs(e).mean()),
                 sequence_lean_rms_px=float(np.sqrt((m ** 2).mean())), sequence_lean_min_px=float(m.min()),
                 sequence_lean_max_px=float(m.max()))
        rep["tests"][d] = r
        print(f"{a.mode} {d}: {r['strips']} strips, mean {r['mean_px']:+.3f} px, |e| {r['mean_abs_px']:.3f} px, "
              f"per sequence {r['sequence_lean_min_px']:+.3f} .. {r['sequence_lean_max_px']:+.3f}, "
              f"RMS {r['sequence_lean_rms_px']:.3f} px")
    with open(a.out + ".json", "w") as fo:
        json.dump(rep, fo, indent=2)


if __name__ == "__main__":
    main()
