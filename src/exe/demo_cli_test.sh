#!/usr/bin/env bash
# The README's main job, `lapose demo`, end to end through the CLI on a
# shorter clip: it renders the video, tracks it live, and leaves the
# outputs it promises — overlay.mp4, poses.csv, summary.json with errors
# against the ground truth within the project's pose targets (X, Y <= 0.5,
# Z <= 1.5 mm, orientation <= 2 deg, means), and the skills report
# (report/report.html, metrics.json, metrics.csv), the tracked run's
# metrics printed beside the ground truth's.
# Usage: demo_cli_test.sh PATH/TO/lapose
set -euo pipefail
lapose=${1:?usage: demo_cli_test.sh PATH/TO/lapose}
work=$(mktemp -d /tmp/lapose-demo-test.XXXXXX)
trap 'rm -rf "$work"' EXIT
"$lapose" demo --out "$work/demo" --frames 60 > "$work/stdout.txt" 2> "$work/stderr.txt" ||
  { cat "$work/stderr.txt"; exit 1; }
for f in overlay.mp4 poses.csv summary.json report/report.html report/metrics.json report/metrics.csv; do
  [ -s "$work/demo/$f" ] || { echo "demo left no $f"; exit 1; }
done
grep -q "skill metrics" "$work/stdout.txt" || { cat "$work/stdout.txt"; exit 1; }
/usr/bin/python3 - "$work/demo" <<'PY'
import json, sys
d = sys.argv[1]
s = json.load(open(f"{d}/summary.json"))
n = s["frames_compared"]
# Live mode drops frames when the machine is busy (CTest runs tests side by
# side), and how many is no business of a test: enough for the statistics.
assert n >= 10, f"only {n} of 60 frames compared"
e = s["error_mm"]
for k, limit in (("x", 0.5), ("y", 0.5), ("z", 1.5)):
    assert e[k]["mean"] <= limit, f"{k} error {e[k]['mean']:.2f} mm > {limit}"
assert s["orientation_error_deg"]["mean"] <= 2.0, f"orientation {s['orientation_error_deg']['mean']:.2f} deg > 2"
m = json.load(open(f"{d}/report/metrics.json"))["sessions"][0]["instruments"][0]
assert "error" not in m, m.get("error")
print(f"demo: {n} frames, Z {e['z']['mean']:.2f} mm, {s['orientation_error_deg']['mean']:.2f} deg, "
      f"path {m['path_length_mm']:.0f} mm")
html = open(f"{d}/report/report.html").read()
assert "<html" in html.lower() and "path" in html.lower(), "report.html is not the report"
PY
# The printed comparison with the ground truth's metrics. (Not their
# agreement: frames dropped under load split the tracked path at its gaps.)
grep -Eq "path [0-9]+ mm \(truth [0-9]+\)" "$work/stdout.txt" || { cat "$work/stdout.txt"; exit 1; }
echo "demo: ok"
