#!/usr/bin/python3
"""Scores `lapose detect` on real in-vivo frames with 2D labels (the
Sznitman et al. MICCAI 2012 laparoscopy frames; measuring only, never
training, never copied into the repository):

  ./build/lapose detect --input ../shared/data/real-invivo-laparoscopy-2012/frames --out invivo.csv
  /usr/bin/python3 train/eval_invivo.py --annotations ../shared/data/real-invivo-laparoscopy-2012/annotations.xml \
      --detections invivo.csv --out results/invivo

Per frame with an annotated instrument: detected (>= 2 of the 5 points),
distance of point 1 to the annotated head point (px; the annotation marks a
point on the metallic head near where the jaws meet the shaft, so a few px
of offset are expected), and the angle between the detected shaft direction
(point 1 toward the farthest detected point) and the annotated one.
With two instruments annotated, point 1 is matched to the nearer one.
Some frames show two instruments but annotate one (frames 1230-1272 of the
set: the pipeline follows the right-hand instrument, the annotation marks
the left); an answer whose tip lies more than FAR_HEAD_SIZES head sizes from
every annotated head point is counted in `answers_far_from_annotated_tools`,
and `angle_within_15deg_near_annotated_tools` scores the others alone — a
diagnostic beside the scores, which count every answer.
Writes OUT/invivo.json and prints a summary.

The whole pipeline (modules 1-5) on the same frames, in 2D:

  ./build/lapose track --input ../shared/data/real-invivo-laparoscopy-2012/frames --camera CAM.yaml \
      --mode offline --jsonl invivo.jsonl
  /usr/bin/python3 train/eval_invivo.py --annotations .../annotations.xml --track invivo.jsonl \
      --camera CAM.yaml --out results/invivo-track

scores, per annotated frame, whether the pipeline gave a pose, the pose's
tip projected into the frame (`tip_px`: the junction as the tip module
places it, through the edge pair) against the annotated head point, and the
pose's axis projected into the frame against the annotated direction; and
module 1 from the same run's points (`points_px`), as above. The frames come
without intrinsics, so CAM.yaml is a nominal 384x288 scope: the projected
tip lies on the ray the pipeline measured and the projected axis on its
edge pair's midline plane, so both 2D answers barely depend on the focal
length chosen (the incision prior, learned from the run's poses, can turn
the axis within that plane).
"""
import argparse
import csv
import json
import math
import os
import re

import cv2
import numpy as np


def read_annotations(path):
    text = open(path).read()
    frames = {}
    for m in re.finditer(r"<frame>(.*?)</frame>", text, re.S):
        body = m.group(1)
        idx = int(re.search(r"<PositionIndex>\s*(\d+)\s*</PositionIndex>", body).group(1))
        tools = []
        for t in re.finditer(r"<tool>\s*([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s+([-\d.eE+]+)\s*</tool>", body):
            row, col, scale, ang = (float(v) for v in t.groups())
            tools.append(dict(x=col, y=row, scale=scale, angle=ang))
        frames[idx] = tools
    return frames


# An answer's tip farther than this many head sizes (the annotation's scale
# `c`) from every annotated head point is on something else: the tip lies a
# median 0.8-0.9 head sizes from the head point (the junction against the
# jaws), p90 1.15.
FAR_HEAD_SIZES = 2.0


def angle_diff_deg(a, b):
    return math.degrees(abs((a - b + math.pi) % (2 * math.pi) - math.pi))


def stats(v):
    v = np.array([x for x in v if x == x])
    if v.size == 0:
        return dict(n=0)
    return dict(n=int(v.size), mean=float(v.mean()), median=float(np.median(v)), p90=float(np.percentile(v, 90)))


def score(frames, ann, what):
    """frames: [(index, tip (u, v) or None, direction angle (rad) or None)];
    `what` names the answer ("detected": >= 2 points; "pose": a pose)."""
    frames_with_tool = found = 0
    dist, dist_rel, angle, lateral, per_frame = [], [], [], [], []
    angle_near = []  # answers within FAR_HEAD_SIZES of an annotated head point
    for idx, tip, direction in frames:
        tools = ann.get(idx, [])
        if not tools:
            continue
        frames_with_tool += 1
        found += direction is not None
        rec = {"frame": idx, what: direction is not None}
        if tip is not None:
            t = min(tools, key=lambda t: math.hypot(t["x"] - tip[0], t["y"] - tip[1]))
            d = math.hypot(t["x"] - tip[0], t["y"] - tip[1])
            dist.append(d)
            dist_rel.append(d / t["scale"] if t["scale"] > 0 else float("nan"))
            rec["tip_distance_px"] = d
            far = t["scale"] > 0 and d > FAR_HEAD_SIZES * t["scale"]
            rec["far_from_annotated_tools"] = bool(far)
            if direction is not None:
                rec["angle_error_deg"] = angle_diff_deg(direction, t["angle"])
                angle.append(rec["angle_error_deg"])
                if not far:
                    angle_near.append(rec["angle_error_deg"])
                # The head point's distance from the answer's shaft line
                # (px): whether the line runs through the instrument at all;
                # the head point sits off the junction along the shaft by
                # design, not across it.
                rec["head_off_line_px"] = abs(math.cos(direction) * (t["y"] - tip[1]) -
                                              math.sin(direction) * (t["x"] - tip[0]))
                lateral.append(rec["head_off_line_px"])
        per_frame.append(rec)
    return dict(frames_with_tool=frames_with_tool, rate=found / max(1, frames_with_tool),
                tip_distance_px=stats(dist), tip_distance_over_head_scale=stats(dist_rel),
                angle_error_deg=stats(angle), head_off_line_px=stats(lateral),
                within_20px=float(np.mean(np.array(dist) < 20)) if dist else 0.0,
                angle_within_15deg=float(np.mean(np.array(angle) < 15)) if angle else 0.0,
                # The shaft found but its ends swapped (tip and handle): the
                # failure a prior on which end is the tip would fix, unlike a
                # miss.
                angle_reversed_over_165deg=float(np.mean(np.array(angle) > 165)) if angle else 0.0,
                # A diagnostic, not a score: answers whose tip lies farther
                # than FAR_HEAD_SIZES head sizes from every annotated head
                # point are on something else — often an instrument the
                # frame's annotation leaves out (checked by drawing them) —
                # and their angle to the annotated direction means little.
                answers_far_from_annotated_tools=int(len(angle) - len(angle_near)),
                angle_within_15deg_near_annotated_tools=float(np.mean(np.array(angle_near) < 15)) if angle_near else 0.0,
                angle_reversed_near_annotated_tools=float(np.mean(np.array(angle_near) > 165)) if angle_near else 0.0,
                ), per_frame


def module1_answer(pts):
    """(point 1, direction point 1 -> farthest point) from up to five points
    [(u, v) or None]; None where fewer than two points."""
    p1 = pts[0]
    found = [p for p in pts if p is not None]
    if p1 is None or len(found) < 2:
        return p1, None
    far = max(found, key=lambda p: math.hypot(p[0] - p1[0], p[1] - p1[1]))
    return p1, math.atan2(far[1] - p1[1], far[0] - p1[0])


def read_detect_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    out = []
    for r in rows:
        idx = int(os.path.splitext(os.path.basename(r["image"]))[0])
        pts = [(float(r[f"p{k}_u"]), float(r[f"p{k}_v"])) if float(r[f"p{k}_conf"]) > 0 else None
               for k in range(1, 6)]
        out.append((idx, *module1_answer(pts)))
    return out


def read_track_jsonl(path, camera, frames_dir):
    """(module 1 frames, pipeline frames) from `lapose track --jsonl` over
    frames_dir (input_index = the folder's sorted order)."""
    fs = cv2.FileStorage(camera, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise SystemExit(f"--camera {camera}: cannot read it (an OpenCV calibration YAML)")
    K = fs.getNode("camera_matrix").mat()
    dist = fs.getNode("distortion_coefficients").mat()
    fs.release()
    if K is None:
        raise SystemExit(f"--camera {camera}: no camera_matrix")
    dist = np.zeros(5) if dist is None else dist.reshape(-1)
    names = sorted(os.listdir(frames_dir))
    m1, pipe = [], []
    with open(path) as f:
        for n, line in enumerate(f, 1):
            try:
                r = json.loads(line)
            except json.JSONDecodeError as e:
                raise SystemExit(f"{path}:{n}: not JSON ({e}); give the file lapose track --jsonl wrote")
            i = int(r["input_index"])
            idx = int(os.path.splitext(names[i])[0])
            pts = [(p[0], p[1]) if p else None for p in (r.get("points_px") or [None] * 5)]
            m1.append((idx, *module1_answer(pts)))
            if r.get("status") in ("ok", "tracked", "held") and r.get("tip_px") and r.get("axis_in_cam"):
                tip = np.array(r["tip_in_cam_mm"], float)
                ends = np.stack([tip, tip + 10.0 * np.array(r["axis_in_cam"], float)])
                uv, _ = cv2.projectPoints(ends.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, dist)
                uv = uv.reshape(-1, 2)
                pipe.append((idx, tuple(r["tip_px"]), math.atan2(uv[1, 1] - uv[0, 1], uv[1, 0] - uv[0, 0])))
            else:
                pipe.append((idx, None, None))
    return m1, pipe


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--annotations", required=True)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--detections", help="CSV written by lapose detect on the frames folder")
    src.add_argument("--track", help="JSON Lines written by lapose track --jsonl on the frames folder")
    ap.add_argument("--camera", help="with --track: the calibration YAML the run used")
    ap.add_argument("--frames", default="", help="with --track: the frames folder the run read (default: "
                    "frames/ beside --annotations), to map input_index to file names")
    ap.add_argument("--out", required=True)
    args = ap.parse_args()
    ann = read_annotations(args.annotations)
    if not ann:
        raise SystemExit(f"{args.annotations}: no <frame> entries")
    source = "Sznitman et al., MICCAI 2012 (annotated laparoscopy frames, 384x288)"
    if args.detections:
        rep, per_frame = score(read_detect_csv(args.detections), ann, "detected")
        rep = dict(frames=len(per_frame), frames_with_tool=rep["frames_with_tool"], detection_rate=rep["rate"],
                   p1_distance_px=rep["tip_distance_px"], p1_distance_over_head_scale=rep["tip_distance_over_head_scale"],
                   angle_error_deg=rep["angle_error_deg"], head_off_line_px=rep["head_off_line_px"],
                   within_20px=rep["within_20px"],
                   angle_within_15deg=rep["angle_within_15deg"],
                   angle_reversed_over_165deg=rep["angle_reversed_over_165deg"], source=source)
        out = dict(summary=rep, per_frame=per_frame)
    else:
        if not args.camera:
            raise SystemExit("--track needs --camera: the calibration YAML given to lapose track")
        frames_dir = args.frames or os.path.join(os.path.dirname(os.path.abspath(args.annotations)), "frames")
        if not os.path.isdir(frames_dir):
            raise SystemExit(f"{frames_dir}: no such folder (give --frames, the folder lapose track read)")
        m1_frames, pipe_frames = read_track_jsonl(args.track, args.camera, frames_dir)
        m1, _ = score(m1_frames, ann, "detected")
        pipe, per_frame = score(pipe_frames, ann, "pose")
        rep = dict(module1=m1, pipeline=pipe, source=source,
                   note="pipeline: the pose's tip and axis projected with --camera (nominal intrinsics)")
        out = dict(summary=rep, per_frame=per_frame)
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "invivo.json"), "w") as f:
        json.dump(out, f, indent=2)
    print(json.dumps(out["summary"], indent=2))


if __name__ == "__main__":
    main()
