#!/usr/bin/env bash
# bench/trace-wakeup.sh: what happens on the master's CPU between the timer firing and the RT thread
# running, for cyclictest and for `rtmaster launch` with and without a PM QoS request of 0 µs on
# /dev/cpu_dma_latency (issue 14, part 2).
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
hold_dma_latency() { # SECONDS: hold a 0-µs PM QoS request for that long (what cyclictest does by default)
    python3 -c 'import os,struct,sys,time
fd=os.open("/dev/cpu_dma_latency",os.O_RDWR); os.write(fd,struct.pack("i",0)); time.sleep(float(sys.argv[1]))' "$1" &
}
run_launch() { # NAME
    local dur=$((SECONDS_TRACED + 4))
    (cd "$OUT" && "$RTMASTER" launch --config "$CONFIG" --duration "$dur" --controller tdc >"$OUT/$1.log" 2>&1) &
    local pid=$!
    sleep 2.5; trace_window "$1"; wait "$pid"
}
echo "== cyclictest -m -p $PRIO -a $RT_CPU -i 1000" >&2
cyclictest -m -p "$PRIO" -a "$RT_CPU" -i 1000 -l $(( (SECONDS_TRACED + 3) * 1000 )) -q >"$OUT/cyclictest.log" 2>&1 &
ct=$!; sleep 1.5; trace_window cyclictest; wait "$ct"
echo "== rtmaster launch (no PM QoS request)" >&2
RTMASTER_CPU_DMA_LATENCY_US=off run_launch launch-no-qos
echo "== rtmaster launch (0 µs PM QoS request held by another process)" >&2
hold_dma_latency $((SECONDS_TRACED + 8)); holder=$!
sleep 0.3; run_launch launch-qos-0; kill "$holder" 2>/dev/null || true
python3 "$REPO/bench/trace_wakeup.py" "$OUT"/cyclictest.trace "$OUT"/launch-no-qos.trace "$OUT"/launch-qos-0.trace | tee "$OUT/summary.md"
echo "results: $OUT" >&2
