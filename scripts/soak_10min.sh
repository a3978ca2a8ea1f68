#!/usr/bin/env bash
# A 10-minute soak, not in CI: 60 000 ticks at Ts = 0.01 s of episodes back to back on one multi-process
# pipeline, a fault every 30 s (cycling through kills, SIGTERMs and stalls of the four restartable stages and
# corrupt messages on two services),
# beside a busy iceoryx2 neighbour (`saarti flood`: 10 000 messages of 4 KiB a second on a service of its own).
# docs/RELIABILITY.md reports a run of it.
#
#   scripts/soak_10min.sh [OUT_DIR]      (default out/soak_10min; SOAK_SECONDS shortens it for a try)
#
# Writes OUT_DIR/records.csv (every tick, as it goes), summary.json (the soak's summary), soak.log (stderr),
# flood.txt (what the neighbour sent and read) and machine.txt (date, uptime before and after, cores).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-out/soak_10min}
seconds=${SOAK_SECONDS:-600}
ns="soak10min$$"
mkdir -p "$out"
cargo build --release -p saarti --bins
saarti=target/release/saarti
{
    echo "start $(date -u '+%Y-%m-%d %H:%M:%S UTC')"
    echo "uptime at start: $(uptime)"
    echo "cores: $(nproc), $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
} > "$out/machine.txt"
"$saarti" flood --namespace "${ns}fl" --seconds $((seconds + 60)) > "$out/flood.txt" 2>&1 &
flood=$!
trap 'kill -TERM "$flood" 2>/dev/null || true' EXIT
set +e
"$saarti" soak --seconds "$seconds" --ts 0.01 --scenario curve-15 \
    --inject kill:publisher,term:sampler,stall:checker+0.5,corrupt:scene,kill:optimizer,stall:sampler+3,term:checker,kill:sampler,stall:optimizer+0.5,corrupt:checker/warm_start,term:publisher,kill:checker \
    --fault-every 30 --namespace "$ns" --out "$out" --json 2> "$out/soak.log" | tee "$out/stdout.txt"
code=${PIPESTATUS[0]}
set -e
{
    echo "end $(date -u '+%Y-%m-%d %H:%M:%S UTC')"
    echo "uptime at end: $(uptime)"
} >> "$out/machine.txt"
kill -TERM "$flood" 2>/dev/null || true
wait "$flood" || true
cat "$out/flood.txt"
exit "$code"
