#!/usr/bin/env python3
"""Tail latency of the pipeline over repeated runs (docs/PERFORMANCE.md, issue 12).

Runs `saarti run ARGS --out DIR/runK --mcap off --json` RUNS times, pools every run's timing.csv and prints
p50 / p99 / max (nearest rank, as the run's JSON) of the cycle and of each stage's compute time, in us, with
the ticks counted and the largest cycles (run, tick, each stage) so their cause can be named.

    python3 benches/scripts/tail_latency.py --runs 4 --out /tmp/tail -- \
        --scenario scenarios/curve-15-ts-0.01.toml --obstacle-ds 60 --mode ipc --clock realtime --rt
"""
import argparse
import csv
import math
import os
import subprocess
import sys

COLUMNS = ["cycle_us", "publisher_us", "sampler_us", "checker_us", "optimizer_us"]


def rank(values, p):
    values = sorted(values)
    return values[max(1, math.ceil(p * len(values))) - 1]


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=4)
    parser.add_argument("--out", default="/tmp/saarti-tail")
    parser.add_argument("--saarti", default="target/release/saarti")
    parser.add_argument("--top", type=int, default=8, help="largest cycles listed")
    parser.add_argument("args", nargs="*", help="arguments of `saarti run` (after --)")
    a = parser.parse_args()
    if a.runs < 1:
        sys.exit("--runs must be >= 1")
    rows = []
    for k in range(1, a.runs + 1):
        out = os.path.join(a.out, f"run{k}")
        cmd = [a.saarti, "run", *a.args, "--out", out, "--mcap", "off", "--json"]
        done = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        if done.returncode != 0:
            sys.exit(f"run {k} failed ({done.returncode}): {' '.join(cmd)}")
        load = open("/proc/loadavg").read().split()[0]
        print(f"run {k}: {done.stdout.strip().splitlines()[0]} (1-min load {load})")
        with open(os.path.join(out, "timing.csv")) as f:
            for row in csv.DictReader(f):
                row = {c: float(v) for c, v in row.items()}
                row["run"] = k
                rows.append(row)
    print(f"{len(rows)} ticks over {a.runs} runs; us, p50 / p99 / max (ticks measured)")
    for c in COLUMNS:
        v = [r[c] for r in rows if not math.isnan(r[c])]
        if v:
            print(f"  {c[:-3]:10s} {rank(v, 0.5):8.0f} {rank(v, 0.99):8.0f} {max(v):8.0f}  ({len(v)})")
    print("largest cycles (run, tick: cycle / publisher / sampler / checker / optimizer, us; - not measured):")
    timed = [r for r in rows if not math.isnan(r["cycle_us"])]
    for r in sorted(timed, key=lambda r: -r["cycle_us"])[: a.top]:
        parts = " / ".join("-" if math.isnan(r[c]) else f"{r[c]:.0f}" for c in COLUMNS)
        print(f"  run {r['run']}, tick {int(r['tick'])}: {parts}")


if __name__ == "__main__":
    main()
