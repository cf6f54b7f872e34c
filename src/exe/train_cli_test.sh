#!/usr/bin/env bash
# lapose train's wiring, with a stand-in recipe (the real one runs for hours;
# train/recipe_smoke_test.sh runs it, once through lapose train): each flag
# reaches the script as its setting, relative paths made absolute (the
# script works from the tree's root), TRAIN_ARGS kept and --threads added to
# it, LAPOSE set to this binary, the script's own exit status returned,
# settings the environment already has and no flag names left alone; bad
# flags are refused before anything runs, with a message.
# Usage: train_cli_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: train_cli_test.sh PATH/TO/lapose}
lapose=$(cd "$(dirname "$lapose")" && pwd)/$(basename "$lapose")
work=$(mktemp -d /tmp/lapose-train-cli-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
fail() { echo "train_cli_test: $*" >&2; exit 1; }
# The stand-in writes what it was given and exits 3, as the recipe does
# when no seed passes the guard.
cat > "$work/recipe.sh" <<'SH'
for v in LAPOSE LAPOSE_DATA LAPOSE_RUNS LAPOSE_RESULTS LAPOSE_MODELS_OUT DETECTOR_SEEDS DETECTOR_CANDIDATES STEPS \
  DETECTOR_RESTART_STEPS REFINER_STEPS EDGE_REFINER_STEPS EDGE_REFINER_SMALL_STEPS TRAIN_ARGS GENERATE_ARGS; do
  echo "$v=${!v-unset}"
done > "$RECIPE_OUT"
exit 3
SH
mkdir -p "$work/here"
rc=0
(cd "$work/here" && env -u LAPOSE RECIPE_OUT="$work/got.txt" TRAIN_ARGS="--batch 4" GENERATE_ARGS="--frames 8" \
  "$lapose" train --script ../recipe.sh --data d --runs ../r --results res --models-out m --seeds "12 13" \
  --candidates 2 --steps 50 --restart-steps 0 --refiner-steps 60 --edge-refiner-steps 70 --edge-refiner-small-steps 80 \
  --threads 1 \
  2> "$work/stderr.txt") || rc=$?
[ "$rc" -eq 3 ] || fail "lapose train exited $rc, not the recipe's 3"
diff "$work/got.txt" - <<EOF || fail "the recipe's settings (above: < got, > expected)"
LAPOSE=$lapose
LAPOSE_DATA=$work/here/d
LAPOSE_RUNS=$work/r
LAPOSE_RESULTS=$work/here/res
LAPOSE_MODELS_OUT=$work/here/m
DETECTOR_SEEDS=12 13
DETECTOR_CANDIDATES=2
STEPS=50
DETECTOR_RESTART_STEPS=0
REFINER_STEPS=60
EDGE_REFINER_STEPS=70
EDGE_REFINER_SMALL_STEPS=80
TRAIN_ARGS=--batch 4 --threads 1
GENERATE_ARGS=--frames 8
EOF
grep -q "lapose train: bash $work/recipe.sh" "$work/stderr.txt" || fail "the command is not printed: $(cat "$work/stderr.txt")"
# No flags: the script's defaults, whatever the environment holds, stay;
# a LAPOSE already set is kept.
rc=0
env RECIPE_OUT="$work/got2.txt" LAPOSE=/somewhere/lapose STEPS=5 "$lapose" train --script "$work/recipe.sh" 2> /dev/null || rc=$?
[ "$rc" -eq 3 ] || fail "without flags lapose train exited $rc, not 3"
grep -qx "LAPOSE=/somewhere/lapose" "$work/got2.txt" || fail "LAPOSE from the environment not kept: $(cat "$work/got2.txt")"
grep -qx "STEPS=5" "$work/got2.txt" || fail "STEPS from the environment not kept"
for v in LAPOSE_DATA DETECTOR_SEEDS DETECTOR_CANDIDATES DETECTOR_RESTART_STEPS; do
  grep -qx "$v=unset" "$work/got2.txt" || fail "$v set without a flag: $(grep "^$v=" "$work/got2.txt")"
done
# --dry-run runs nothing.
env RECIPE_OUT="$work/got3.txt" "$lapose" train --script "$work/recipe.sh" --dry-run --seeds 10 2> "$work/dry.txt"
[ ! -e "$work/got3.txt" ] || fail "--dry-run ran the recipe"
grep -q "DETECTOR_SEEDS=10" "$work/dry.txt" || fail "--dry-run does not print the settings"
# Refused before anything runs: no seed, a count of 0, a missing recipe.
refused() {
  local want=$1 msg=$2
  shift 2
  rc=0
  env RECIPE_OUT="$work/bad.txt" "$lapose" train "$@" > "$work/bad.log" 2>&1 || rc=$?
  [ "$rc" -eq "$want" ] || fail "lapose train $* exited $rc, not $want"
  [ ! -e "$work/bad.txt" ] || fail "lapose train $* ran the recipe"
  grep -q -- "$msg" "$work/bad.log" || fail "lapose train $*: no message '$msg' in: $(cat "$work/bad.log")"
}
refused 2 "give the detector's seeds" --script "$work/recipe.sh" --seeds " "
refused 105 "not in range 1 to 100" --script "$work/recipe.sh" --candidates 0
refused 2 "is not there" --script "$work/nope.sh"
echo "train_cli_test: ok"
