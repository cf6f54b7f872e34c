#!/usr/bin/env bash
# The unseen-scope test set and three replicates of it that differ only in
# seed (motion, textures, lighting; same scope, incision and layout), each
# evaluated with the same flags, and the spread of their means: one run's
# means move with its one incision estimate (models/README.md), so two
# detector or pipeline variants are compared here by the median over four runs.
#   scripts/eval-replicates.sh OUT [lapose eval flags...]
#   scripts/eval-replicates.sh results/rep-base
#   scripts/eval-replicates.sh results/rep-views8 --refiner-views 8
# Generates data/detector-test (seed 9001) and data/detector-test-s90{11,21,31}
# when missing (about a minute each here), then writes OUT/<set>/summary.json
# and OUT/replicates.json. Run from the repository root after building.
set -euo pipefail
cd "$(dirname "$0")/.."
if [ $# -lt 1 ]; then
  echo "usage: scripts/eval-replicates.sh OUT [lapose eval flags...]" >&2
  exit 2
fi
out=$1
shift
lapose=./build/lapose
sets=(data/detector-test)
[ -f data/detector-test/manifest.json ] ||
  "$lapose" generate --config configs/detector-test.yaml --out data/detector-test --overwrite
for seed in 9011 9021 9031; do
  d=data/detector-test-s$seed
  [ -f "$d/manifest.json" ] || "$lapose" generate --config configs/detector-test.yaml --seed "$seed" --out "$d" --overwrite
  sets+=("$d")
done
mkdir -p "$out"
summaries=()
for d in "${sets[@]}"; do
  name=$(basename "$d")
  echo "== $name" >&2
  "$lapose" eval --data "$d" --detector model --out "$out/$name" "$@" > "$out/$name.txt"
  summaries+=("$out/$name/summary.json")
done
/usr/bin/python3 scripts/summarize-replicates.py --out "$out/replicates.json" "${summaries[@]}"
