#!/usr/bin/env bash
# bench/wake-spin.sh: does waking early and spinning to the deadline (realtime.wake_spin_us) pay?
# Alternates, N times: cyclictest, `launch` with wake_spin_us = 0, `launch` with wake_spin_us = SPIN.
# Same CPU, priority and period (bench/configs/six-joints-1khz.toml). Prints one line per run.
#
#   bench/wake-spin.sh [PAIRS=3] [DURATION_S=10] [SPIN_US=200]
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
PAIRS=${1:-3}; DURATION_S=${2:-10}; SPIN_US=${3:-200}
RTMASTER=${RTMASTER:-$REPO/target/release/rtmaster}
CONFIG="$REPO/bench/configs/six-joints-1khz.toml"
out=$(mktemp -d); trap 'rm -rf "$out"' EXIT
echo "machine: $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ); $PAIRS × $DURATION_S s"
for i in $(seq 1 "$PAIRS"); do
    cyclictest -m -p 80 -a 1 -i 1000 -l $((DURATION_S * 1000)) -q -h 20000 --histfile="$out/ct.hist" >/dev/null 2>&1
    python3 "$REPO/bench/summarize.py" hist "$out/ct.hist" | python3 -c 'import json,sys; d=json.load(sys.stdin); print("cyclictest            wake p50 %s / p99 %s / p99.9 %s / max %s us" % (d["p50_us"], d["p99_us"], d["p999_us"], d["max_us"]))'
    for spin in 0 "$SPIN_US"; do
        sed -E "s/^wake_spin_us = [0-9]+/wake_spin_us = $spin/" "$CONFIG" >"$out/c.toml"
        (cd "$out" && "$RTMASTER" launch --config "$out/c.toml" --duration "$DURATION_S" --controller tdc >"$out/l.txt" 2>&1) || true
        printf 'launch spin %4s us    ' "$spin"
        grep -E "^wake latency" "$out/l.txt" | sed 's/; reply/\n                      reply/' | head -2 | tr '\n' ' '
        echo; printf '                      '; grep -E "^WKC complete" "$out/l.txt" || echo "(no WKC line: $(tail -1 "$out/l.txt"))"
    done
done
