#!/usr/bin/python3
"""Chooses among detector trainings that differ only in their seed.

The detector recipe's result swings with the seed: seed 7 gave a usable
network, seed 8 one whose points 2-5 stay under the threshold (point 1 7.7 px
off, depth 1.6 mm; models/README.md). So scripts/train-detector.sh trains
several seeds and keeps the one whose poses are best through the whole C++
pipeline (`lapose eval`, with the point-1 refiner and edge refiners given
here) on a selection set that no training and no test set shares
(configs/detector-select.yaml: its own two scopes, incision and seed).

Score (lower is better): the capped mean tip error, the mean over the frames
with a tool of min(tip error, CAP) in mm, a frame without a pose counting
CAP (--cap-mm, default 10). It weighs accuracy and lost frames in one
number, in the unit users judge the tracker by, and a few gross errors
cannot dominate it. A candidate whose training failed the trainer's
--min-val-detection guard (it exited 3 and left RUN/guard_failed) or that
has no export is not scored.

  /usr/bin/python3 train/select_detector.py --data data/detector-select \\
      --refiner runs/refiner/model.onnx --edge-refiner runs/edge-refiner/model.onnx \\
      --edge-refiner-small runs/edge-refiner-small/model.onnx \\
      --candidate runs/detector-s7 --candidate runs/detector-s8 --out results/detector-select

Writes OUT/selection.json (every candidate's figures, the choice) and
OUT/<candidate>/ (its lapose eval output); prints a table. Exit status 1
when no candidate could be scored.
"""
import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile


def capped_mean_mm(per_frame_csv, frames_with_tool, cap_mm):
    """Mean of min(tip error, cap) over frames with a tool; no pose counts cap."""
    total, posed = 0.0, 0
    with open(per_frame_csv) as f:
        for row in csv.DictReader(f):
            if row["status"] != "ok" or row["gt_x_mm"] == "":
                continue
            total += min(float(row["err_mm"]), cap_mm)
            posed += 1
    posed = min(posed, frames_with_tool)
    return (total + cap_mm * (frames_with_tool - posed)) / max(frames_with_tool, 1)


def score_candidate(args, run_dir, out_dir):
    """lapose eval of one candidate; its figures, or None with the reason."""
    model = os.path.join(run_dir, "model.onnx")
    if not os.path.isfile(model):
        return None, f"no {model} (training not finished or not exported)"
    guard = os.path.join(run_dir, "guard_failed")
    if os.path.exists(guard):
        return None, f"its training failed the validation guard ({guard})"
    with tempfile.TemporaryDirectory() as models:
        # The C++ side resolves `--detector model` and its companions in
        # LAPOSE_MODEL_DIR under the shipped names.
        for src, name in ((model, "lapose-detector.onnx"), (args.refiner, "lapose-refiner.onnx"),
                          (args.edge_refiner, "lapose-edge-refiner.onnx"),
                          (args.edge_refiner_small, "lapose-edge-refiner-small.onnx")):
            if src:
                os.symlink(os.path.abspath(src), os.path.join(models, name))
        env = dict(os.environ, LAPOSE_MODEL_DIR=models)
        cmd = [args.lapose, "eval", "--data", args.data, "--detector", "model", "--out", out_dir, "--quiet"]
        if not args.edge_refiner_small:  # frames upscaled 2.5x or more get --edge-refiner then
            cmd += ["--edge-refiner-small", "none"]
        done = subprocess.run(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    if done.returncode != 0:
        return None, f"lapose eval failed ({done.returncode}): {done.stdout.strip()[-400:]}"
    with open(os.path.join(out_dir, "summary.json")) as f:
        s = json.load(f)
    tool = s["frames_with_tool"]
    return {
        "model": model,
        "capped_mean_tip_error_mm": capped_mean_mm(os.path.join(out_dir, "per_frame.csv"), tool, args.cap_mm),
        "frames_with_tool": tool,
        "frames_with_pose": s["frames_with_pose"],
        "tip_error_median_mm": s["error_mm"]["euclid"]["median"],
        "z_error_median_mm": s["error_mm"]["z"]["median"],
        "orientation_median_deg": s["orientation_error_deg"]["median"],
        "point1_mean_px": s["tip_reprojection_px"]["mean"],
        "detection_rate": s["point_detection_rate"],
    }, ""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", required=True, help="the selection set (a lapose dataset)")
    ap.add_argument("--candidate", action="append", required=True, help="a detector run folder (repeatable)")
    ap.add_argument("--refiner", required=True, help="the point-1 refiner ONNX the candidates run with")
    ap.add_argument("--edge-refiner", required=True, help="the edge refiner ONNX the candidates run with")
    ap.add_argument("--edge-refiner-small", default="",
                    help="the edge refiner for frames upscaled 2.5x or more to the working width (a selection set "
                         "512 px wide or under); not given: --edge-refiner on every frame")
    ap.add_argument("--out", required=True)
    ap.add_argument("--cap-mm", type=float, default=10.0, help="tip error cap, and the cost of a frame without a pose")
    ap.add_argument("--lapose", default="./build/lapose")
    args = ap.parse_args()
    for path, what in ((args.data, "--data"), (args.refiner, "--refiner"), (args.edge_refiner, "--edge-refiner"),
                       (args.lapose, "--lapose"), (args.edge_refiner_small or args.lapose, "--edge-refiner-small")):
        if not os.path.exists(path):
            sys.exit(f"select_detector: {what} {path} does not exist")
    if not os.path.isfile(os.path.join(args.data, "manifest.json")):
        sys.exit(f"select_detector: {args.data} is not a lapose dataset (no manifest.json); generate it: "
                 "./build/lapose generate --config configs/detector-select.yaml --out data/detector-select")
    if not args.cap_mm > 0:
        sys.exit("select_detector: --cap-mm must be > 0")
    os.makedirs(args.out, exist_ok=True)
    results = {}
    for run_dir in args.candidate:
        name = os.path.basename(os.path.normpath(run_dir))
        out_dir = os.path.join(args.out, name)
        shutil.rmtree(out_dir, ignore_errors=True)
        print(f"scoring {run_dir} on {args.data} ...", flush=True)
        figures, why = score_candidate(args, run_dir, out_dir)
        results[name] = figures if figures else {"model": os.path.join(run_dir, "model.onnx"), "not_scored": why}
        if not figures:
            print(f"  not scored: {why}", flush=True)
    scored = {k: v for k, v in results.items() if "not_scored" not in v}
    chosen = min(scored, key=lambda k: scored[k]["capped_mean_tip_error_mm"]) if scored else None
    print(f"{'candidate':<20} {'capped mean':>11} {'poses':>9} {'tip med':>8} {'Z med':>7} {'orient':>7} {'p1 px':>6}")
    def fmt(x, spec):  # medians are null without a pose
        return "-" if x is None else format(x, spec)
    for k, v in results.items():
        if "not_scored" in v:
            print(f"{k:<20} {'-':>11}   not scored: {v['not_scored']}")
            continue
        print(f"{k:<20} {v['capped_mean_tip_error_mm']:>8.3f} mm {v['frames_with_pose']:>4}/{v['frames_with_tool']:<4} "
              f"{fmt(v['tip_error_median_mm'], '>5.3f')} mm {fmt(v['z_error_median_mm'], '>5.3f')} "
              f"{fmt(v['orientation_median_deg'], '>6.3f')}° {fmt(v['point1_mean_px'], '>6.2f')}"
              f"{'   <- chosen' if k == chosen else ''}")
    with open(os.path.join(args.out, "selection.json"), "w") as f:
        json.dump({"data": args.data, "cap_mm": args.cap_mm, "refiner": args.refiner,
                   "edge_refiner": args.edge_refiner, "edge_refiner_small": args.edge_refiner_small or None,
                   "candidates": results,
                   "chosen": results[chosen]["model"] if chosen else None,
                   "chosen_run": next((c for c in args.candidate
                                       if os.path.basename(os.path.normpath(c)) == chosen), None)}, f, indent=2)
    if not chosen:
        sys.exit("select_detector: no candidate could be scored")


if __name__ == "__main__":
    main()
