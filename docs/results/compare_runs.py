#!/usr/bin/env python3
"""Compare two Monte Carlo `runs.csv` files run by run (the same seed and draws).

Usage: compare_runs.py OLD/runs.csv NEW/runs.csv --old-name version_5 --new-name version_6 [--out changed.csv]

Prints how many runs differ at all, how many differ by more than --tolerance relative (default 1e-6) in some
numeric column, and every run whose outcome (accident, collision, off road, stopped, ticks) changed. With
--out, writes one row per run and column beyond the tolerance: initial_condition, road, strategy, draw,
field, old value, new value.
"""

import argparse
import csv
import math
import sys

KEY = ("initial_condition", "road", "strategy", "draw")
OUTCOME = ("accident", "collision", "off_road", "stopped", "ticks", "error")


def read(path):
    with open(path, newline="") as f:
        return {tuple(r[k] for k in KEY): r for r in csv.DictReader(f)}


def relative_gap(a, b):
    try:
        x, y = float(a), float(b)
    except ValueError:
        return 0.0 if a == b else math.inf
    if x == y or (math.isnan(x) and math.isnan(y)):
        return 0.0
    return abs(x - y) / max(abs(x), abs(y), 1e-300)


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old")
    parser.add_argument("new")
    parser.add_argument("--old-name", default="old")
    parser.add_argument("--new-name", default="new")
    parser.add_argument("--tolerance", type=float, default=1e-6)
    parser.add_argument("--out")
    args = parser.parse_args()
    old, new = read(args.old), read(args.new)
    if old.keys() != new.keys():
        sys.exit(f"the two files hold different runs ({len(old)} and {len(new)})")
    fields = [f for f in next(iter(new.values())) if f not in KEY]
    any_change, beyond, changed_rows, outcomes = 0, 0, [], []
    for key in old:
        a, b = old[key], new[key]
        gaps = {f: relative_gap(a[f], b[f]) for f in fields}
        if any(g > 0 for g in gaps.values()):
            any_change += 1
        big = [f for f, g in gaps.items() if g > args.tolerance]
        if big:
            beyond += 1
            changed_rows += [(*key, f, a[f], b[f]) for f in big]
        moved = [f for f in OUTCOME if a[f] != b[f]]
        if moved:
            outcomes.append((key, {f: (a[f], b[f]) for f in moved}))
    print(f"{len(old)} runs: {any_change} differ somewhere, {beyond} by more than {args.tolerance:g} relative")
    became = sum(1 for _, m in outcomes if m.get("accident", ("", ""))[1] == "true")
    no_longer = sum(1 for _, m in outcomes if m.get("accident", ("", ""))[1] == "false")
    print(f"accidents: {became} runs became one, {no_longer} are no longer one")
    print(f"{len(outcomes)} changed outcome or tick count:")
    for key, moved in outcomes:
        what = ", ".join(f"{f} {x} -> {y}" for f, (x, y) in moved.items())
        print(f"  {'/'.join(key)}: {what}")
    if args.out:
        with open(args.out, "w", newline="") as f:
            writer = csv.writer(f, lineterminator="\n")
            writer.writerow([*KEY, "field", args.old_name, args.new_name])
            writer.writerows(changed_rows)


if __name__ == "__main__":
    main()
