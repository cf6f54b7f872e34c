#!/usr/bin/env bash
# The session report in a real browser (Debian's headless Chromium): it must
# load from a file with no network, without console errors, with every plot
# in the rendered DOM; a screenshot is kept for a person to look at.
# Usage: report_browser_test.sh PATH/TO/lapose OUTDIR
set -euo pipefail
lapose=${1:?usage: report_browser_test.sh PATH/TO/lapose OUTDIR}
out=${2:?usage: report_browser_test.sh PATH/TO/lapose OUTDIR}
browser=$(command -v chromium || command -v chromium-browser || true)
if [ -z "$browser" ]; then echo "chromium not installed (scripts/install-deps.sh installs it)"; exit 1; fi
work=$(mktemp -d /tmp/lapose-report-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
"$lapose" generate --out "$work/data" --frames 90 --width 640 --height 360 --sequence-frames 45 --seed 11 --quiet
# Two sessions side by side: the ground truth, and the same with a gap.
"$lapose" metrics "$work/data" --out "$work/one" --ground-truth "$work/data" > /dev/null
"$lapose" metrics "$work/data" "$work/data" --compare --out "$work/two" > /dev/null
for r in one two; do
  html="$work/$r/report.html"
  # --no-sandbox: CI runs as root; no network is touched by a file:// page without links.
  timeout 120 "$browser" --headless --no-sandbox --disable-gpu --enable-logging=stderr --v=0 \
    --virtual-time-budget=3000 --dump-dom "file://$html" > "$work/$r.dom" 2> "$work/$r.log"
  if grep -E "Uncaught|ERROR:CONSOLE|Failed to load resource" "$work/$r.log"; then
    echo "console errors while loading $r/report.html"; exit 1
  fi
  grep -q 'id="metrics"' "$work/$r.dom"
  n=$(grep -o '<svg id="[a-z]*[0-9_]*"' "$work/$r.dom" | wc -l)
  echo "$r: $n plots in the rendered DOM"
  [ "$n" -ge 6 ] || { echo "expected at least 6 plots in $r/report.html"; exit 1; }
  timeout 120 "$browser" --headless --no-sandbox --disable-gpu --hide-scrollbars --window-size=1400,2200 \
    --screenshot="$out/report_$r.png" "file://$html" 2> /dev/null
  test "$(stat -c %s "$out/report_$r.png")" -gt 20000
done
grep -q 'id="error0"' "$work/one.dom"      # ground truth given: error over time
grep -q 'id="path1_0"' "$work/two.dom"     # second session drawn beside the first
echo "report browser test passed; screenshots in $out"
