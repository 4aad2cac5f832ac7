#!/usr/bin/env bash
# bench/trace-silent.sh: what ran on the joints' CPU when a whole cycle went unanswered (issue 14.4).
#
#   bench/trace-silent.sh [--out DIR] [--seconds S] [--config FILE] [-- LAUNCH_ARGS...]
#
# Runs `rtmaster launch --duration S --controller tdc` (default 10 s, the built-in configuration)
# while ftrace records the emulators' CPU on the monotonic trace clock, with the scheduler
# (sched_switch, sched_wakeup), system calls (raw_syscalls), interrupts and softirqs, expired
# kernel timers (timer_expire_entry: which timer_list function; hrtimer expiries; the local timer
# interrupt), workqueue items and user page faults. Then
# bench/trace_silent.py reads the session's /rtmaster/cycle_timing, finds every steady-state
# cycle no joint answered (ZERO), and prints for each what ran on the emulators' CPU between the
# frame before and the verdict: the tasks by time on CPU, the longest system calls, the kernel
# timers and work items, and the gaps between silent cycles (a period shows there).
# EMU_CPU (default 0) is the emulators' CPU (realtime.emulator_cpu). Needs root (tracefs,
# SCHED_FIFO). BUFFER_KB: trace buffer of that CPU (default 200000; see trace-stats.txt for overruns).
set -euo pipefail
REPO=$(cd "$(dirname "$0")/.." && pwd)
OUT="" SECONDS_RUN=10 CONFIG=""
while [ $# -gt 0 ]; do
    case "$1" in
        --out) OUT=$2; shift 2 ;;
        --seconds) SECONDS_RUN=$2; shift 2 ;;
        --config) CONFIG=$2; shift 2 ;;
        --) shift; break ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "trace-silent.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done
RTMASTER=${RTMASTER:-$REPO/target/release/rtmaster}
OUT=${OUT:-/tmp/rtmaster-trace-silent-$(date +%Y%m%d-%H%M%S)}
mkdir -p "$OUT"
[ "$(id -u)" = 0 ] || { echo "trace-silent.sh: needs root" >&2; exit 1; }
cfg_args=()
[ -n "$CONFIG" ] && cfg_args=(--config "$(realpath "$CONFIG")")
# An instance of its own (instances/rtmaster-trace-silent): other tracing on the machine keeps
# its buffer and settings. trace-cmd's own recorder needs /proc/sys/kernel/ftrace_enabled, which
# a container may not write; tracefs needs nothing more.
T=/sys/kernel/tracing
[ -e "$T/trace" ] || mount -t tracefs nodev "$T"
I="$T/instances/rtmaster-trace-silent"
[ -d "$I" ] || mkdir "$I"
events=(sched/sched_switch sched/sched_wakeup raw_syscalls/sys_enter raw_syscalls/sys_exit
        irq/irq_handler_entry irq/irq_handler_exit irq/softirq_entry irq/softirq_exit
        timer/timer_expire_entry timer/timer_expire_exit workqueue/workqueue_execute_start
        workqueue/workqueue_execute_end irq_vectors/local_timer_entry irq_vectors/local_timer_exit
        timer/hrtimer_expire_entry exceptions/page_fault_user)
echo 0 >"$I/tracing_on"; echo >"$I/trace"
printf '%x\n' $((1 << ${EMU_CPU:-0})) >"$I/tracing_cpumask"
echo "${BUFFER_KB:-200000}" >"$I/buffer_size_kb"
echo mono >"$I/trace_clock"
for e in "${events[@]}"; do echo 1 >"$I/events/$e/enable"; done
la=$(cut -d' ' -f1-3 /proc/loadavg)
echo "load average before: $la" | tee "$OUT/load.txt" >&2
echo 1 >"$I/tracing_on"
(cd "$OUT" && "$RTMASTER" launch "${cfg_args[@]}" --duration "$SECONDS_RUN" --controller tdc "$@" \
    >"$OUT/launch.out" 2>"$OUT/launch.err") || echo "trace-silent.sh: launch exited $? (see $OUT/launch.err)" >&2
echo 0 >"$I/tracing_on"
echo "load average after: $(cut -d' ' -f1-3 /proc/loadavg)" | tee -a "$OUT/load.txt" >&2
cp "$I/trace" "$OUT/cpu0.txt"
grep -m1 -i "lost\|overrun" "$I/per_cpu/cpu${EMU_CPU:-0}/stats" >>"$OUT/load.txt" || true
cat "$I/per_cpu/cpu${EMU_CPU:-0}/stats" >"$OUT/trace-stats.txt"
echo 0 >"$I/events/enable"; echo >"$I/trace"; rmdir "$I"
session=$(find "$OUT/runs" -mindepth 1 -maxdepth 1 -type d | sort | tail -1)
python3 "$REPO/bench/trace_silent.py" "$session" "$OUT/cpu0.txt" "$RTMASTER" | tee "$OUT/summary.md"
echo "results: $OUT" >&2
