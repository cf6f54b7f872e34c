#!/usr/bin/python3
"""Says whether exported ONNX models carry the same weights as others,
and where they differ.

Why not md5sum alone: an exported file's metadata records the paths its
training was given (training_data, fine_tuned_from), so the recipe run
with other folders (`lapose train --runs /elsewhere`) makes a file whose
md5 differs while every weight is the same, bit for bit. This tells the
two cases apart: the recipe (scripts/train-detector.sh) runs it on each
file it trains, against the repository's shipped one, before installing.

Usage:
  train/compare_models.py NEW.onnx SHIPPED.onnx [NEW2.onnx SHIPPED2.onnx ...] [--require-same]

One line per pair:
  identical file                  the bytes are the same (md5 given)
  the same weights                every tensor equal bit for bit; the
                                  metadata keys that differ are named
  weights differ                  how many tensors, and the largest
                                  absolute and relative difference
  a different network             the tensors' names or shapes differ
A missing SHIPPED file is reported and skipped. Exit status: 0; 1 with
--require-same when some pair does not have the same weights; 2 when a
NEW file is missing or a file is not an ONNX model.
"""
import argparse
import hashlib
import os
import sys

import numpy as np


def md5(path):
    h = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def load(path):
    import onnx
    from onnx import numpy_helper
    try:
        model = onnx.load(path)
    except Exception as e:  # onnx raises DecodeError and others for a file that is not a model
        raise SystemExit(f"compare_models: {path}: not an ONNX model ({e})") from None
    tensors = {t.name: numpy_helper.to_array(t) for t in model.graph.initializer}
    meta = {p.key: p.value for p in model.metadata_props}
    return tensors, meta


def compare(new_path, old_path):
    """(same_weights, line)"""
    new_md5 = md5(new_path)
    if new_md5 == md5(old_path):
        return True, f"identical file (md5 {new_md5})"
    new_t, new_m = load(new_path)
    old_t, old_m = load(old_path)
    if set(new_t) != set(old_t) or any(new_t[k].shape != old_t[k].shape for k in new_t):
        return False, (f"a different network ({len(new_t)} tensors here, {len(old_t)} there; "
                       "names or shapes differ)")
    differing = [k for k in new_t if not np.array_equal(new_t[k], old_t[k])]
    if differing:
        abs_diff = rel_diff = 0.0
        for k in differing:
            d = float(np.max(np.abs(new_t[k].astype(np.float64) - old_t[k])))
            abs_diff = max(abs_diff, d)
            rel_diff = max(rel_diff, d / max(float(np.max(np.abs(old_t[k]))), 1e-30))
        return False, (f"weights differ: {len(differing)} of {len(new_t)} tensors, largest difference "
                       f"{abs_diff:.3g} (relative to the tensor's largest {rel_diff:.3g})")
    keys = sorted(k for k in set(new_m) | set(old_m) if new_m.get(k) != old_m.get(k))
    what = "; ".join(f"{k}: {new_m.get(k, '(none)')!r} here, {old_m.get(k, '(none)')!r} there" for k in keys)
    return True, (f"the same weights ({len(new_t)} tensors, bit for bit)"
                  + (f"; metadata differs in {what}" if keys else "; only the file's layout differs"))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+", metavar="NEW SHIPPED", help="pairs of ONNX files")
    ap.add_argument("--require-same", action="store_true",
                    help="exit 1 unless every pair has the same weights")
    args = ap.parse_args()
    if len(args.files) % 2:
        ap.error(f"{len(args.files)} files given: give them in pairs, NEW SHIPPED")
    all_same = True
    for new_path, old_path in zip(args.files[::2], args.files[1::2]):
        if not os.path.isfile(new_path):
            raise SystemExit(f"compare_models: {new_path}: no such file")
        if not os.path.isfile(old_path):
            print(f"{new_path}: nothing to compare with ({old_path} does not exist)")
            continue
        same, line = compare(new_path, old_path)
        all_same &= same
        print(f"{new_path} against {old_path}: {line}")
    sys.exit(1 if args.require_same and not all_same else 0)


if __name__ == "__main__":
    try:
        main()
    except SystemExit as e:
        if isinstance(e.code, str):
            print(e.code, file=sys.stderr)
            sys.exit(2)
        raise
