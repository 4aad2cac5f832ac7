#!/usr/bin/env bash
# bench/cycle-ab.sh: alternated runs (ABAB...) of `rtmaster launch` variants: the cycle's cost
# (wake-to-sent, "compute"), the round trip and the working counter with start-up counted apart
# (bench/wkc.py), the RT thread's steady-state page faults and allocator calls, the load average.
#
#   bench/cycle-ab.sh PAIRS DURATION_S CONFIG VARIANT...
#
# VARIANT is NAME=BINARY[+ENV=VALUE...][+cfg:KEY=VALUE...], e.g.
#   before=/tmp/rtm-before/rtmaster  doorbell=target/release/rtmaster+RTMASTER_JOINT_WAKE=doorbell
#   cpu1=target/release/rtmaster+cfg:emulator_cpu=1   (rewrites the line `KEY = …` of CONFIG)
# Logs are read with $INSPECT (default: this tree's target/release/rtmaster), whatever built them,
# so an older variant's sessions are split by the same rule (daemon/src/inspect/wkc.rs).
# Every pair runs each variant once, in the order given. CONFIG is a configuration file (e.g.
# bench/configs/six-joints-4khz.toml); its duration is replaced by DURATION_S. Needs root for
# SCHED_FIFO. Results: one line per run on stdout (markdown), files under $AB_OUT (default /tmp/rtmaster-ab-<time>).
# With SPIKE_US=N a cyclictest runs beside each launch on the emulators' CPU (the variant's
# realtime.emulator_cpu; priority 75, the config's period) recording every wake-up more than N µs
# late; bench/wkc.py then counts a miss right after such a stall as one.
set -euo pipefail

REPO=$(cd "$(dirname "$0")/.." && pwd)
[ $# -ge 4 ] || { sed -n '2,12p' "$0"; exit 2; }
PAIRS=$1 DURATION_S=$2 CONFIG=$3
shift 3
OUT=${AB_OUT:-/tmp/rtmaster-ab-$(date +%Y%m%d-%H%M%S)}
INSPECT=${INSPECT:-$REPO/target/release/rtmaster}
mkdir -p "$OUT"
cfg="$OUT/$(basename "$CONFIG")"
sed -E "s/^duration_s = [0-9.]+/duration_s = $DURATION_S.0/" "$CONFIG" >"$cfg"

echo "| run | variant | load avg (others' emulators before/after) | wake p50/p99/p99.9/max µs | compute p50/p99/p99.9/max µs | round trip p50/p99/p99.9/max µs | WKC all cycles | start-up cycles | steady COMPLETE (incomplete/zero; after a stall / other) | skipped | CPU 0 spikes | RT faults / allocs |"
echo "|---|---|---|---|---|---|---|---|---|---|---|---|"
for p in $(seq 1 "$PAIRS"); do
    for v in "$@"; do
        name=${v%%=*}
        rest=${v#*=}
        bin=${rest%%+*}
        envs=()
        if [ "$rest" != "$bin" ]; then
            IFS='+' read -r -a envs <<<"${rest#*+}"
        fi
        dir="$OUT/$name-p$p"
        mkdir -p "$dir"
        vcfg="$dir/$(basename "$CONFIG")"
        cp "$cfg" "$vcfg"
        kept=()
        for e in ${envs[@]+"${envs[@]}"}; do
            if [[ $e == cfg:*=* ]]; then
                kv=${e#cfg:}
                key=${kv%%=*} val=${kv#*=}
                grep -q "^$key = " "$vcfg" || { echo "cycle-ab.sh: $CONFIG has no line '$key = '" >&2; exit 2; }
                sed -i -E "s|^$key = [^#]*|$key = $val   |" "$vcfg"
            else
                kept+=("$e")
            fi
        done
        envs=(${kept[@]+"${kept[@]}"})
        la=$(cut -d' ' -f1 /proc/loadavg)
        # Other engineers' emulators on the machine (they share CPU 0 at the same priority).
        others=$(pgrep -fc 'joint-emulator --joint' || true)
        ctpid=""
        if [ -n "${SPIKE_US:-}" ]; then
            period_us=$(awk '/^period_ns/ {gsub("_","",$3); print int($3/1000); exit}' "$cfg")
            emu_cpu=$(awk '/^emulator_cpu/ {print $3; exit}' "$vcfg")
            cyclictest -m -a "$emu_cpu" -p 75 -i "$period_us" -D "$((DURATION_S + 8))" -q \
                --spike="$SPIKE_US" --spike-nodes=10000 >"$dir/spikes.txt" 2>&1 &
            ctpid=$!
        fi
        (cd "$dir" && env ${envs[@]+"${envs[@]}"} "$bin" launch --config "$vcfg" --controller tdc >launch.out 2>launch.err) || {
            echo "| $p | $name | $la | launch failed: $(tail -1 "$dir/launch.err") |"
            continue
        }
        others="$others/$(pgrep -fc 'joint-emulator --joint' || true)"
        if [ -n "$ctpid" ]; then kill -INT "$ctpid" 2>/dev/null || true; wait "$ctpid" 2>/dev/null || true; fi
        session=$(find "$dir" -mindepth 2 -maxdepth 2 \( -type d -o -name '*.mcap' \) | sort | tail -1)
        "$INSPECT" inspect "$session" --json >"$dir/inspect.json"
        python3 "$REPO/bench/wkc.py" "$session" "$INSPECT" ${SPIKE_US:+"$dir/spikes.txt"} >"$dir/wkc.json"
        python3 - "$dir" "$p" "$name" "$la ($others)" <<'EOF'
import json, re, sys
d, p, name, la = sys.argv[1:]
i = json.load(open(f"{d}/inspect.json"))
w = json.load(open(f"{d}/wkc.json"))
out = open(f"{d}/launch.out").read() + open(f"{d}/launch.err").read()
def q(k):
    x = i.get(k) or {}
    return "/".join(f"{x.get(s, float('nan')):.1f}" for s in ("p50", "p99", "p99_9", "max"))
faults = re.search(r"page faults of the RT thread: (\d+) minor / (\d+) major in the steady-state", out)
alloc = re.search(r"steady-state loop over \d+ cycles: (\d+) allocator calls", out)
s = w["steady"]
print(f"| {p} | {name} | {la} | {q('wake_latency_us')} | {q('compute_us')} | {q('round_trip_us')} | "
      f"{w['all_cycles_complete_pct']} % | {w['startup']['cycles']} | {s['complete_pct']} % "
      f"({s['incomplete']}/{s['zero']}; {s['misses_after_a_stall']}/{s['misses_other']}) | "
      f"{i.get('missed_deadlines_total')} | {w.get('emulator_cpu_spikes')} | "
      f"{faults.group(1) if faults else '?'}+{faults.group(2) if faults else '?'} / {alloc.group(1) if alloc else '?'} |")
EOF
    done
done
echo "results: $OUT" >&2
