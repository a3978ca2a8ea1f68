#!/usr/bin/env python3
"""The Monte Carlo study of saarti (the paper's Table II) as Ray tasks, one per shard, merged by saarti.

    python montecarlo.py --saarti target/release/saarti --shards 8 --out study \
        [--runs-per-cell 100] [--seed 2019] [--base FILE.toml] \
        [--address ADDRESS | --num-cpus N --object-store-mb M]

Each task runs `saarti montecarlo --shard K/N --jobs 1` in a temporary folder of the node it lands on and
returns the shard's runs.csv and manifest.json; the driver writes them to OUT/shard-K/ and runs `saarti merge`
(which refuses shards of different seeds, draws, base scenarios or programs), which writes
OUT/runs.csv, OUT/summary.json and OUT/table.txt: the table `saarti montecarlo` gives in one process, byte
for byte (every draw has its own seeded random stream, so the split does not change a number). A shard is
idempotent, so Ray may retry a task whose worker died (max_retries). Without --address the script starts a
local Ray instance with --num-cpus workers and a small object store (the tasks pass a few kB each), so it
does not crowd /dev/shm; with --address it joins a running cluster, whose nodes must all have the saarti
binary at the same path. Exit status: 0 on success, 1 when a shard or the merge fails, 2 on a usage error.
"""

import argparse
import os
import pathlib
import subprocess
import sys
import tempfile

# no usage report to a server (this runs where there may be no network)
os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")

import ray  # noqa: E402


# What a shard hands to the merge: its rows and its manifest (seed, draws, base scenario, program, K/N),
# which `saarti merge` checks.
SHARD_FILES = ("runs.csv", "manifest.json")


@ray.remote(num_cpus=1, max_retries=2)
def run_shard(saarti, k, n, runs_per_cell, seed, base):
    """One shard in a fresh folder; its runs.csv and manifest.json as bytes (what the driver and `saarti
    merge` need, wherever the task ran)."""
    with tempfile.TemporaryDirectory(prefix=f"saarti-shard-{k}-") as out:
        args = [
            saarti, "montecarlo", "--shard", f"{k}/{n}", "--runs-per-cell", str(runs_per_cell),
            "--seed", str(seed), "--jobs", "1", "--out", out,
        ]
        if base:
            args += ["--base", base]
        done = subprocess.run(args, capture_output=True, text=True)
        if done.returncode != 0:
            raise RuntimeError(f"shard {k}/{n} failed ({done.returncode}): {done.stderr.strip()}")
        return k, {name: pathlib.Path(out, name).read_bytes() for name in SHARD_FILES}


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--saarti", required=True, help="path of the saarti binary (the same on every node)")
    parser.add_argument("--shards", type=int, required=True, help="number of Ray tasks N")
    parser.add_argument("--out", required=True, help="folder of the merged study (and of the shards' rows)")
    parser.add_argument("--runs-per-cell", type=int, default=100)
    parser.add_argument("--seed", type=int, default=2019)
    parser.add_argument("--base", help="a TOML scenario for `saarti montecarlo --base`")
    parser.add_argument("--address", help="a running Ray cluster to join (default: a local instance)")
    parser.add_argument("--num-cpus", type=int, default=2, help="CPUs of the local instance")
    parser.add_argument("--object-store-mb", type=int, default=100, help="object store of the local instance, MB")
    args = parser.parse_args()
    if args.shards < 1 or args.runs_per_cell < 1:
        parser.error("--shards and --runs-per-cell must be at least 1")
    saarti = str(pathlib.Path(args.saarti).resolve())
    if not os.access(saarti, os.X_OK):
        parser.error(f"--saarti: {saarti} is not an executable")
    base = str(pathlib.Path(args.base).resolve()) if args.base else None

    if args.address:
        ray.init(address=args.address)
    else:
        ray.init(
            num_cpus=args.num_cpus,
            object_store_memory=args.object_store_mb * 1024 * 1024,
            include_dashboard=False,
        )
    try:
        tasks = [
            run_shard.remote(saarti, k, args.shards, args.runs_per_cell, args.seed, base)
            for k in range(1, args.shards + 1)
        ]
        try:
            results = ray.get(tasks)
        except ray.exceptions.RayTaskError as e:
            print(f"montecarlo.py: {e}", file=sys.stderr)
            return 1
    finally:
        ray.shutdown()

    out = pathlib.Path(args.out)
    shard_dirs = []
    for k, files in sorted(results):
        d = out / f"shard-{k}"
        d.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (d / name).write_bytes(data)
        shard_dirs.append(str(d))
    merge = [
        saarti, "merge", *shard_dirs, "--runs-per-cell", str(args.runs_per_cell), "--seed", str(args.seed),
        "--out", str(out),
    ]
    done = subprocess.run(merge, capture_output=True, text=True)
    sys.stdout.write(done.stdout)
    if done.returncode != 0:
        print(f"montecarlo.py: merge failed: {done.stderr.strip()}", file=sys.stderr)
        return 1
    print(f"montecarlo.py: {args.shards} Ray tasks merged into {out}/runs.csv, summary.json, table.txt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
