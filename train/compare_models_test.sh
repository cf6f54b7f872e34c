#!/usr/bin/env bash
# train/compare_models.py, which the recipe runs on each file it trains
# against the shipped one: on the shipped detector itself, on copies of it
# with one metadata value and then one weight changed, against another
# network, and on bad input. Each verdict, and the exit status under
# --require-same, must be the one the docstring promises.
# Usage: train/compare_models_test.sh
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
repo=$(cd "$here/.." && pwd)
work=$(mktemp -d /tmp/lapose-compare-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
shipped=$repo/models/lapose-detector.onnx
/usr/bin/python3 - "$shipped" "$work" <<'PY'
import sys
import numpy as np
import onnx
from onnx import numpy_helper
src, work = sys.argv[1], sys.argv[2]
m = onnx.load(src)
for p in m.metadata_props:
    if p.key == "fine_tuned_from":
        p.value = "/elsewhere/runs/detector-s10/checkpoint.pt"
onnx.save(m, f"{work}/meta.onnx")
t = m.graph.initializer[3]
a = numpy_helper.to_array(t).copy()
a.flat[0] = np.nextafter(a.flat[0], np.float32(np.inf))  # one weight, one float step
t.CopyFrom(numpy_helper.from_array(a, t.name))
onnx.save(m, f"{work}/weight.onnx")
PY
cmp_models() { /usr/bin/python3 "$repo/train/compare_models.py" "$@"; }
expect() {  # expect WHAT OUTPUT PATTERN
  if ! grep -q -- "$3" <<< "$2"; then
    echo "compare_models_test: $1: expected /$3/, got: $2" >&2
    exit 1
  fi
}
out=$(cmp_models "$shipped" "$shipped" --require-same)
expect "a file against itself" "$out" ": identical file (md5 [0-9a-f]\{32\})$"
out=$(cmp_models "$work/meta.onnx" "$shipped" --require-same)
expect "a path changed in the metadata" "$out" \
  "the same weights (56 tensors, bit for bit); metadata differs in fine_tuned_from: '/elsewhere/runs/detector-s10/checkpoint.pt' here, 'runs/detector-s10/checkpoint.pt' there$"
rc=0
out=$(cmp_models "$work/weight.onnx" "$shipped" --require-same) || rc=$?
expect "one weight one float step off" "$out" "weights differ: 1 of 56 tensors, largest difference [0-9.e-]*"
[ "$rc" -eq 1 ] || { echo "compare_models_test: --require-same with a weight changed exited $rc (expected 1)" >&2; exit 1; }
out=$(cmp_models "$work/weight.onnx" "$shipped")  # without --require-same: 0
out=$(cmp_models "$repo/models/lapose-refiner.onnx" "$shipped")
expect "another network" "$out" "a different network (30 tensors here, 56 there; names or shapes differ)$"
out=$(cmp_models "$shipped" "$work/absent.onnx" --require-same)
expect "nothing shipped to compare with" "$out" "nothing to compare with ($work/absent.onnx does not exist)$"
for bad in "$work/absent.onnx $shipped" "$repo/README.md $shipped" "$shipped"; do
  rc=0
  # shellcheck disable=SC2086  # the pairs are split on purpose
  err=$(cmp_models $bad 2>&1 >/dev/null) || rc=$?
  [ "$rc" -eq 2 ] && [ -n "$err" ] || { echo "compare_models_test: '$bad' exited $rc with '$err' (expected 2 and a message)" >&2; exit 1; }
done
echo "compare_models_test: every verdict as documented"
