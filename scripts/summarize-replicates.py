#!/usr/bin/python3
"""Per-run means of several `lapose eval` summaries, and their median and range.

  scripts/summarize-replicates.py [--out replicates.json] RUN/summary.json...

Why a median over runs: within one run, every frame after the first 30 shares
one incision estimate, so a run's mean orientation and depth move together
with that one draw (models/README.md); the spread over runs shows how much.
"""
import argparse
import json
import statistics
import sys

# (label, path in summary.json, unit)
FIGURES = [
    ("X", ("error_mm", "x", "mean"), "mm"),
    ("Y", ("error_mm", "y", "mean"), "mm"),
    ("Z", ("error_mm", "z", "mean"), "mm"),
    ("orientation", ("orientation_error_deg", "mean"), "deg"),
    ("point 1 (detector)", ("point_error_px", "p1", "mean"), "px"),
    ("tip in image", ("tip_reprojection_px", "mean"), "px"),
    ("incision error", None, "mm"),
    ("pose rate", None, "%"),
]


def figure(summary, label, path):
    if label == "incision error":
        scopes = summary.get("incision", {}).get("scopes", [])
        errs = [s["error_mm"] for s in scopes if s.get("has_estimate")]
        return statistics.mean(errs) if errs else None
    if label == "pose rate":
        return 100.0 * summary["frames_with_pose"] / max(1, summary["frames_with_tool"])
    v = summary
    for k in path:
        if not isinstance(v, dict) or k not in v:
            return None
        v = v[k]
    return v


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("summaries", nargs="+", help="summary.json files written by lapose eval")
    ap.add_argument("--out", default="", help="also write the table as JSON")
    args = ap.parse_args()
    runs = []
    for p in args.summaries:
        try:
            with open(p) as f:
                runs.append((p, json.load(f)))
        except (OSError, json.JSONDecodeError) as e:
            sys.exit(f"{p}: cannot read an eval summary ({e}); run lapose eval first")
    table = {}
    print(f"{'':24s}" + "".join(f"{'run ' + str(i + 1):>9s}" for i in range(len(runs))) + "   median   min-max")
    for label, path, unit in FIGURES:
        vals = [figure(s, label, path) for _, s in runs]
        have = [v for v in vals if v is not None]
        if not have:
            continue
        table[label] = dict(unit=unit, runs=vals, median=statistics.median(have), min=min(have), max=max(have))
        cells = "".join(f"{v:9.3f}" if v is not None else f"{'-':>9s}" for v in vals)
        print(f"{label + ' (' + unit + ')':24s}{cells} {statistics.median(have):8.3f}   {min(have):.3f}-{max(have):.3f}")
    print("runs: " + ", ".join(p for p, _ in runs))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(dict(runs=[p for p, _ in runs], figures=table), f, indent=2)


if __name__ == "__main__":
    main()
