#!/usr/bin/env bash
# bench/jitter.sh: rtmaster's wake-up latency and cycle figures next to a cyclictest baseline taken on
# the same host, with the same period, priority and CPU as the master's RT thread, idle and with the
# other core loaded; then the scale runs (12 joints at 1 kHz, 6 joints at 2 and 4 kHz).
#
#   bench/jitter.sh [--duration-s S] [--quick] [--pairs N] [--only cyclictest|rtmaster|all] [--out DIR]
#
# The 1 kHz idle comparison is run as N alternated pairs (cyclictest, rtmaster, cyclictest, ...;
# default 3), and summary.md gives each pair's ratios and their median and spread: one pair on a
# shared VM can be off by a factor of two either way.
#
# Needs root (SCHED_FIFO), cyclictest (Debian rt-tests), stress-ng and python3. Writes machine.md,
# one JSON per run, the raw histograms and logs, and summary.md into DIR (bench/results/<time>).
# Judge rtmaster against the cyclictest rows of the same run, never against absolute numbers.
set -euo pipefail

REPO=$(cd "$(dirname "$0")/.." && pwd)
BENCH="$REPO/bench"
DURATION_S=60
PAIRS=3
ONLY=all
OUT=""
RTMASTER=${RTMASTER:-$REPO/target/release/rtmaster}
# Latency histogram range: 1 us buckets up to here, beyond it cyclictest counts overflows.
HIST_RANGE_US=20000

while [ $# -gt 0 ]; do
    case "$1" in
        --duration-s) DURATION_S=$2; shift 2 ;;
        --quick) DURATION_S=10; shift ;;
        --pairs) PAIRS=$2; shift 2 ;;
        --only) ONLY=$2; shift 2 ;;
        --out) OUT=$2; shift 2 ;;
        -h|--help) sed -n '2,14p' "$0"; exit 0 ;;
        *) echo "jitter.sh: unknown argument $1" >&2; exit 2 ;;
    esac
done
case "$ONLY" in cyclictest|rtmaster|all) ;; *) echo "jitter.sh: --only cyclictest|rtmaster|all" >&2; exit 2 ;; esac
OUT=${OUT:-$BENCH/results/$(date +%Y%m%d-%H%M%S)}
mkdir -p "$OUT/raw" "$OUT/runs"

# The master's RT thread settings, read from the bench config so both halves use the same ones.
realtime_value() { # KEY FILE
    awk -v key="$1" '/^\[/{s=($0=="[realtime]")} s && $1==key {print $3; exit}' "$2"
}
CONFIG_1KHZ="$BENCH/configs/six-joints-1khz.toml"
PRIO=$(realtime_value master_priority "$CONFIG_1KHZ")
RT_CPU=$(realtime_value master_cpu "$CONFIG_1KHZ")
# "The other core loaded": a CPU other than the master's, whichever CPU the emulators use (with
# `realtime.emulator_cpu` = master_cpu the emulators share the master's CPU and the load must not).
LOAD_CPU=$(awk -v rt="$RT_CPU" -v n="$(nproc)" 'BEGIN { for (c = 0; c < n; c++) if (c != rt) { print c; exit } print rt }')

need() { command -v "$1" >/dev/null || { echo "jitter.sh: $1 not found ($2)" >&2; exit 1; }; }
need python3 "apt-get install python3"
need cyclictest "apt-get install rt-tests"
need stress-ng "apt-get install stress-ng"
[ "$(id -u)" = 0 ] || echo "jitter.sh: warning: not root; SCHED_FIFO $PRIO and mlockall may be refused" >&2

# ---------------------------------------------------------------------------------------------------
# The rtmaster interface, in one place. `launch` runs the daemon and its joint emulators for
# cycle.duration_s and writes a session folder under [log] dir (relative to the working directory);
# `inspect SESSION --json` prints the figures summarize.py maps (RTMASTER_KEYS there).
launch_rtmaster() { # CONFIG (cwd: the run's directory)
    "$RTMASTER" launch --config "$1"
}
inspect_session() { # SESSION
    "$RTMASTER" inspect "$1" --json
}
# ---------------------------------------------------------------------------------------------------

# Steal time (CPU taken by the hypervisor), summed over CPUs, in USER_HZ ticks.
steal_ticks() { awk '/^cpu /{print $9}' /proc/stat; }
TICK_HZ=$(getconf CLK_TCK)
steal_pct() { # TICKS_BEFORE TICKS_AFTER SECONDS
    python3 -c "import sys; b,a,s,hz,n=map(float,sys.argv[1:]); print(round(100*(a-b)/hz/s/n,2))" \
        "$1" "$2" "$3" "$TICK_HZ" "$(nproc)"
}

# The 1/5/15-minute load averages (other builds on a shared host show up here), as `uptime` prints them.
loadavg() { cut -d' ' -f1-3 /proc/loadavg; }

STRESS_PID=""
start_load() {
    stress-ng --cpu 1 --taskset "$LOAD_CPU" --timeout "$((DURATION_S + 60))s" --quiet &
    STRESS_PID=$!
    sleep 1
}
stop_load() {
    if [ -n "$STRESS_PID" ]; then
        kill "$STRESS_PID" 2>/dev/null || true
        wait "$STRESS_PID" 2>/dev/null || true
        STRESS_PID=""
    fi
}
trap stop_load EXIT

isolation() { # isolcpus=, nohz_full=, rcu_nocbs= of the kernel command line, or "none"
    local found
    found=$(tr ' ' '\n' </proc/cmdline | grep -E '^(isolcpus|nohz_full|rcu_nocbs)=' | tr '\n' ' ' || true)
    echo "${found:-none}"
}

machine_facts() {
    local hz preempt
    if [ -r "/boot/config-$(uname -r)" ]; then
        hz="$(grep -E '^CONFIG_HZ=' "/boot/config-$(uname -r)" | cut -d= -f2) (/boot/config-$(uname -r))"
    elif [ -r /proc/config.gz ]; then
        hz="$(zcat /proc/config.gz | grep -E '^CONFIG_HZ=' | cut -d= -f2) (/proc/config.gz)"
    elif grep -q '^jiffies:' /proc/timer_list 2>/dev/null; then
        local j0 j1
        j0=$(awk '/^jiffies:/{print $2; exit}' /proc/timer_list); sleep 2
        j1=$(awk '/^jiffies:/{print $2; exit}' /proc/timer_list)
        hz="$(( (j1 - j0) / 2 )) (measured: jiffies over 2 s)"
    else
        hz="unknown (no kernel config, /proc/timer_list unreadable)"
    fi
    # -r can be true while the read itself is refused (debugfs under a locked-down kernel).
    if preempt=$(cat /sys/kernel/debug/sched/preempt 2>/dev/null); then
        preempt="$preempt (/sys/kernel/debug/sched/preempt)"
    else
        preempt="$(dmesg 2>/dev/null | grep -m1 -o 'Dynamic Preempt: .*' || true)"
        preempt="${preempt:+$preempt (dmesg)}"
        preempt="${preempt:-see uname -v}"
    fi
    [ -e /sys/kernel/realtime ] && preempt="$preempt; /sys/kernel/realtime=$(cat /sys/kernel/realtime)"
    cat <<EOF
| fact | value |
|---|---|
| date | $(date -u +%Y-%m-%dT%H:%M:%SZ) |
| kernel | $(uname -r) |
| uname -v | $(uname -v) |
| preemption | $preempt |
| HZ | $hz |
| CPU | $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ //'), $(nproc) online ($(cat /sys/devices/system/cpu/online)) |
| virtualisation | $(systemd-detect-virt 2>/dev/null || echo unknown)$(grep -qw hypervisor /proc/cpuinfo && echo ', hypervisor flag set') |
| RT throttling | sched_rt_runtime_us=$(cat /proc/sys/kernel/sched_rt_runtime_us) per sched_rt_period_us=$(cat /proc/sys/kernel/sched_rt_period_us) |
| isolcpus / nohz_full | $(isolation) |
| cpufreq governor | $(cat /sys/devices/system/cpu/cpu0/cpufreq/scaling_governor 2>/dev/null || echo 'n/a') |
| cyclictest | $(cyclictest --help 2>&1 | head -1) |
| stress-ng | $(stress-ng --version 2>&1 | head -1) |
| RT thread | SCHED_FIFO $PRIO on CPU $RT_CPU; load: stress-ng --cpu 1 --taskset $LOAD_CPU |
EOF
}

run_cyclictest() { # NAME PERIOD_US LOAD(idle|load)
    local name=$1 period_us=$2 load=$3 loops cmd s0 s1 la
    loops=$((DURATION_S * 1000000 / period_us))
    cmd="cyclictest -m -p $PRIO -a $RT_CPU -i $period_us -l $loops -q -h $HIST_RANGE_US"
    la=$(loadavg)
    echo "== $name: $cmd ($load; load average before: $la)" >&2
    [ "$load" = load ] && start_load
    s0=$(steal_ticks)
    # shellcheck disable=SC2086
    $cmd --histfile="$OUT/raw/$name.hist" >"$OUT/raw/$name.log" 2>&1
    s1=$(steal_ticks)
    stop_load
    python3 "$BENCH/summarize.py" hist "$OUT/raw/$name.hist" "command=$cmd" "load=$load" "loadavg=$la" \
        "period_us=$period_us" "steal_pct=$(steal_pct "$s0" "$s1" "$DURATION_S")" >"$OUT/$name.json"
}

first_error() { # LOG: its first line mentioning an error, else its last line
    grep -m1 -i 'error' "$1" || tail -1 "$1"
}

not_run() { # NAME REASON
    python3 -c 'import json,sys; print(json.dumps({"kind":"rtmaster","status":sys.argv[1]}))' \
        "not run: $2" >"$OUT/$1.json"
    echo "   $1 not run: $2" >&2
}

run_rtmaster() { # NAME CONFIG LOAD BASELINE
    local name=$1 config=$2 load=$3 baseline=$4 dir cfg session s0 s1 la
    dir="$OUT/runs/$name"
    mkdir -p "$dir"
    cfg="$dir/$(basename "$config")"
    sed -E "s/^duration_s = [0-9.]+/duration_s = $DURATION_S.0/" "$config" >"$cfg"
    la=$(loadavg)
    echo "== $name: rtmaster launch --config $(basename "$config") ($load; load average before: $la)" >&2
    if ! "$RTMASTER" config --check "$cfg" >"$OUT/raw/$name.check" 2>&1; then
        not_run "$name" "config rejected: $(tail -1 "$OUT/raw/$name.check")"; return
    fi
    [ "$load" = load ] && start_load
    s0=$(steal_ticks)
    if ! (cd "$dir" && launch_rtmaster "$cfg") >"$OUT/raw/$name.log" 2>&1; then
        stop_load
        not_run "$name" "rtmaster launch failed: $(first_error "$OUT/raw/$name.log")"; return
    fi
    s1=$(steal_ticks)
    stop_load
    session=$(find "$dir" -mindepth 2 -maxdepth 2 -newer "$cfg" \( -type d -o -name '*.mcap' \) \
        -printf '%T@ %p\n' | sort -n | tail -1 | cut -d' ' -f2-)
    if [ -z "$session" ]; then
        not_run "$name" "no session written under $dir"; return
    fi
    if ! inspect_session "$session" >"$OUT/raw/$name.inspect.json" 2>"$OUT/raw/$name.inspect.err"; then
        not_run "$name" "rtmaster inspect --json failed: $(first_error "$OUT/raw/$name.inspect.err")"; return
    fi
    python3 "$BENCH/summarize.py" inspect "$OUT/raw/$name.inspect.json" "baseline=$baseline" \
        "config=$(basename "$config")" "load=$load" "session=$session" "loadavg=$la" \
        "launch_log=$OUT/raw/$name.log" \
        "steal_pct=$(steal_pct "$s0" "$s1" "$DURATION_S")" >"$OUT/$name.json"
}

rtmaster_ready() {
    [ "$ONLY" != cyclictest ] || return 1
    if [ ! -x "$RTMASTER" ]; then
        echo "== building $RTMASTER" >&2
        (cd "$REPO" && cargo build --release -p rtmaster -p joint-emulator) >&2
    fi
}

machine_facts | tee "$OUT/machine.md" >&2
echo "duration per run: $DURATION_S s" >>"$OUT/machine.md"

WANT_RT=0
rtmaster_ready && WANT_RT=1
want_ct() { [ "$ONLY" != rtmaster ]; }

# Each rtmaster run right after its baseline, so both see the same host conditions.
for i in $(seq 1 "$PAIRS"); do
    want_ct && run_cyclictest "cyclictest-1khz-idle-p$i" 1000 idle
    [ $WANT_RT = 1 ] && run_rtmaster "rtmaster-6j-1khz-idle-p$i" "$BENCH/configs/six-joints-1khz.toml" idle "cyclictest-1khz-idle-p$i"
done
want_ct && run_cyclictest cyclictest-1khz-load 1000 load
[ $WANT_RT = 1 ] && run_rtmaster rtmaster-6j-1khz-load "$BENCH/configs/six-joints-1khz.toml" load cyclictest-1khz-load
[ $WANT_RT = 1 ] && run_rtmaster rtmaster-12j-1khz-idle "$BENCH/configs/twelve-joints-1khz.toml" idle "cyclictest-1khz-idle-p$PAIRS"
want_ct && run_cyclictest cyclictest-2khz-idle 500 idle
[ $WANT_RT = 1 ] && run_rtmaster rtmaster-6j-2khz-idle "$BENCH/configs/six-joints-2khz.toml" idle cyclictest-2khz-idle
want_ct && run_cyclictest cyclictest-4khz-idle 250 idle
[ $WANT_RT = 1 ] && run_rtmaster rtmaster-6j-4khz-idle "$BENCH/configs/six-joints-4khz.toml" idle cyclictest-4khz-idle

python3 "$BENCH/summarize.py" table "$OUT" | tee "$OUT/summary.md"
echo "results: $OUT" >&2
