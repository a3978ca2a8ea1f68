#!/usr/bin/env bash
# Regenerates every picture in docs/figures from the commands written in docs/RESULTS.md.
# Run from the repository root after `cargo build --release`.
set -euo pipefail
cd "$(dirname "$0")/../.."
saarti=target/release/saarti
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
for road in wet:0.55 dry:0.95; do
    name=${road%%:*}; mu=${road##*:}
    for strategy in non-adaptive saa-rti; do
        "$saarti" run --scenario curve-15 --mu-act "$mu" --strategy "$strategy" --out "$out/$name-$strategy" --json \
            | tail -n 1 >"docs/figures/fig3-$name-$strategy.json"
        cp "$out/$name-$strategy/run.svg" "docs/figures/fig3-$name-$strategy.svg"
    done
done
cp docs/figures/fig3-wet-saa-rti.svg docs/figures/run-curve-15-wet-saa-rti.svg
"$saarti" local-minima --out "$out/local-minima" --json | tail -n 1 >docs/figures/local-minima.json
cp "$out/local-minima/local_minima.svg" docs/figures/local-minima.svg
