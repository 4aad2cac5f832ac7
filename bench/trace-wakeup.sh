#!/usr/bin/env bash
# bench/trace-wakeup.sh: what happens on the master's CPU between the timer firing and the RT thread
# running, for cyclictest and for `rtmaster launch` with its PM QoS request on /dev/cpu_dma_latency
# (realtime.cpu_latency_limit_us = 0, the default) and without one (-1) (issue 14, part 2).
#
#   bench/trace-wakeup.sh [--out DIR] [--seconds S]
#
# Needs root and tracefs (mounted here if absent). Traces only the RT CPU (realtime.master_cpu of the
# bench config), on the monotonic trace clock, with the events timer:hrtimer_start, power:cpu_idle, irq_vectors:local_timer_entry, timer:hrtimer_expire_entry,
# sched:sched_wakeup and sched:sched_switch, for S seconds (default 2) in the middle of each run, then
# prints per run: which idle state the CPU slept in before each RT wake-up, the time from the sleep's
# programmed expiry to the timer interrupt's entry (hardware and hypervisor), and from there to the RT
# thread running (the guest kernel) (bench/trace_wakeup.py).
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
OUT=""
SECONDS_TRACED=2
while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT=$2; shift 2 ;;
        --seconds) SECONDS_TRACED=$2; shift 2 ;;
        -h|--help) sed -n '2,12p' "$0"; exit 0 ;;
        *) echo "trace-wakeup.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done
RTMASTER=${RTMASTER:-$REPO/target/release/rtmaster}
CONFIG="$REPO/bench/configs/six-joints-1khz.toml"
realtime_value() { awk -v key="$1" '/^\[/{s=($0=="[realtime]")} s && $1==key {print $3; exit}' "$CONFIG"; }
PRIO=$(realtime_value master_priority)
RT_CPU=$(realtime_value master_cpu)
OUT=${OUT:-$REPO/bench/results/trace-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$OUT"
[ "$(id -u)" = 0 ] || { echo "trace-wakeup.sh: needs root (tracefs, SCHED_FIFO)" >&2; exit 1; }
T=/sys/kernel/tracing
[ -e "$T/trace" ] || mount -t tracefs nodev "$T"
command -v cyclictest >/dev/null || { echo "trace-wakeup.sh: cyclictest not found (apt-get install rt-tests)" >&2; exit 1; }

trace_window() { # NAME: trace RT_CPU for SECONDS_TRACED seconds into OUT/NAME.trace
    echo 0 >"$T/tracing_on"; echo >"$T/trace"
    printf '%x\n' $((1 << RT_CPU)) >"$T/tracing_cpumask"
    echo 8192 >"$T/buffer_size_kb"
    echo mono >"$T/trace_clock"   # same clock as the hrtimers' expiry times
    for e in timer/hrtimer_start power/cpu_idle irq_vectors/local_timer_entry timer/hrtimer_expire_entry sched/sched_wakeup sched/sched_switch; do
        echo 1 >"$T/events/$e/enable"
    done
    echo 1 >"$T/tracing_on"; sleep "$SECONDS_TRACED"; echo 0 >"$T/tracing_on"
    cp "$T/trace" "$OUT/$1.trace"
    echo 0 >"$T/events/enable"
}
run_launch() { # NAME CPU_LATENCY_LIMIT_US
    local dur=$((SECONDS_TRACED + 4)) cfg="$OUT/$1.toml"
    sed -E "s/^cpu_latency_limit_us = -?[0-9]+/cpu_latency_limit_us = $2/" "$CONFIG" >"$cfg"
    grep -q "^cpu_latency_limit_us = $2\b" "$cfg" || { echo "trace-wakeup.sh: $CONFIG has no cpu_latency_limit_us" >&2; exit 1; }
    (cd "$OUT" && "$RTMASTER" launch --config "$cfg" --duration "$dur" --controller tdc >"$OUT/$1.log" 2>&1) &
    local pid=$!
    sleep 2.5; trace_window "$1"; wait "$pid"
}
echo "== cyclictest -m -p $PRIO -a $RT_CPU -i 1000" >&2
cyclictest -m -p "$PRIO" -a "$RT_CPU" -i 1000 -l $(( (SECONDS_TRACED + 3) * 1000 )) -q >"$OUT/cyclictest.log" 2>&1 &
ct=$!; sleep 1.5; trace_window cyclictest; wait "$ct"
echo "== rtmaster launch, realtime.cpu_latency_limit_us = -1 (no PM QoS request)" >&2
run_launch launch-no-limit -1
echo "== rtmaster launch, realtime.cpu_latency_limit_us = 0 (the default)" >&2
run_launch launch-limit-0 0
python3 "$REPO/bench/trace_wakeup.py" "$OUT"/cyclictest.trace "$OUT"/launch-no-limit.trace "$OUT"/launch-limit-0.trace | tee "$OUT/summary.md"
grep -H "^wake latency" "$OUT"/launch-*.log | sed "s|^$OUT/||" | tee -a "$OUT/summary.md"
echo "results: $OUT" >&2
