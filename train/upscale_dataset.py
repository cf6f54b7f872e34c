#!/usr/bin/python3
"""Writes a copy of a lapose dataset upscaled to a working width, the way the
tracker upscales small frames before its geometry stages
(src/lapose/camera/working_resolution.h): bilinear cv::resize of every frame
(nearest for the masks), each scope's camera scaled with it (focal lengths
by the size ratio, principal point with pixel centres at integer
coordinates: u' = (u + 0.5) s - 0.5; distortion unchanged, it acts on
normalised coordinates), and every 2D label of ground_truth.csv mapped the
same way. 3D truth is unchanged. Frames are re-encoded as JPEG at quality 97.

  /usr/bin/python3 train/upscale_dataset.py data/train-edges-640 data/train-edges-640up --width 1280

Why: the edge refiner is trained on strips of such frames too, so that it
knows the blurred, upscaled edge an ordinary 640x360 scope gives the tracker
(models/README.md, "Edge refiner").
"""
import argparse
import csv
import json
import os
import shutil
import sys

import cv2


def scaled_camera(path_in, path_out, width):
    fs = cv2.FileStorage(path_in, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise SystemExit(f"{path_in}: cannot read the camera calibration")
    K, D = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    w, h = int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())
    fs.release()
    if K is None or w <= 0 or h <= 0:
        raise SystemExit(f"{path_in}: no camera_matrix or image size")
    if width <= w:
        raise SystemExit(f"{path_in}: frames are {w} px wide, not narrower than --width {width}")
    w2, h2 = width, int(round(h * width / w))
    sx, sy = w2 / w, h2 / h
    K2 = K.copy()
    K2[0, 0] *= sx
    K2[1, 1] *= sy
    K2[0, 2] = (K[0, 2] + 0.5) * sx - 0.5
    K2[1, 2] = (K[1, 2] + 0.5) * sy - 0.5
    fs = cv2.FileStorage(path_out, cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", w2)
    fs.write("image_height", h2)
    fs.write("camera_matrix", K2)
    fs.write("distortion_coefficients", D)
    fs.release()
    return (w2, h2), sx, sy


def pixel_column(name):
    """'u', 'v' or None: p1_u, left_v0, ... are image coordinates."""
    for axis in ("u", "v"):
        if name.endswith("_" + axis) or (len(name) > 3 and name[-3:-1] == "_" + axis and name[-1].isdigit()):
            return axis
    return None


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("src", help="lapose dataset folder (lapose generate)")
    ap.add_argument("dst", help="output folder (replaced)")
    ap.add_argument("--width", type=int, default=1280, help="working width (px), as --min-working-width")
    args = ap.parse_args()
    manifest_path = os.path.join(args.src, "manifest.json")
    if not os.path.exists(manifest_path):
        raise SystemExit(f"{args.src}: no manifest.json (not a lapose dataset?)")
    with open(manifest_path) as f:
        manifest = json.load(f)
    if not manifest.get("complete", False):
        raise SystemExit(f"{args.src}: dataset is incomplete; regenerate it")
    if os.path.abspath(args.src) == os.path.abspath(args.dst):
        raise SystemExit("src and dst are the same folder")
    if os.path.exists(args.dst):
        shutil.rmtree(args.dst)
    shutil.copytree(args.src, args.dst, ignore=shutil.ignore_patterns("*.jpg", "*.png"))
    scopes = [scaled_camera(os.path.join(args.src, c), os.path.join(args.dst, c), args.width)
              for c in manifest["cameras"]]
    with open(os.path.join(args.src, "ground_truth.csv")) as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise SystemExit(f"{args.src}/ground_truth.csv: no rows")
    keys = list(rows[0].keys())
    columns = {k: pixel_column(k) for k in keys}
    for i, r in enumerate(rows):
        size, sx, sy = scopes[int(r["camera"])]
        for name, interp, flags in (("image", cv2.INTER_LINEAR, cv2.IMREAD_COLOR),
                                    ("mask", cv2.INTER_NEAREST, cv2.IMREAD_UNCHANGED)):
            if not r.get(name):
                continue
            img = cv2.imread(os.path.join(args.src, r[name]), flags)
            if img is None:
                raise SystemExit(f"{args.src}/{r[name]}: cannot read")
            out = os.path.join(args.dst, r[name])
            os.makedirs(os.path.dirname(out), exist_ok=True)
            cv2.imwrite(out, cv2.resize(img, size, interpolation=interp), [cv2.IMWRITE_JPEG_QUALITY, 97])
        for k, axis in columns.items():
            if axis and r[k] not in ("", "nan"):
                s = sx if axis == "u" else sy
                r[k] = "%.4f" % ((float(r[k]) + 0.5) * s - 0.5)
        if i % 500 == 0:
            print(f"upscale {args.src}: {i}/{len(rows)}", file=sys.stderr)
    with open(os.path.join(args.dst, "ground_truth.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, keys)
        w.writeheader()
        w.writerows(rows)
    print(f"{args.dst}: {len(rows)} rows at {args.width} px wide")


if __name__ == "__main__":
    main()
