#!/usr/bin/env bash
# The figure that matters for the real clock (issue 11): default 24-s `launch` runs on the realtime
# clock, TDC and ST-TDC alternated (ABAB…), each against its lockstep twin (deterministic, = `sim`).
# Prints one markdown row per run: RMS after 0.5 s per joint and its ratio to lockstep, quick stops,
# bus stalls ridden through, deadline misses, exit status. Usage: bench/real-clock.sh [RUNS] [DURATION_S]
# Extra `launch` arguments for every run (lockstep and realtime) in LAUNCH_ARGS, e.g.
# LAUNCH_ARGS="--transport ethercat" or LAUNCH_ARGS="--config FILE".
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-3}
duration=${2:-24}
bin=target/release/rtmaster
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "launch arguments: ${LAUNCH_ARGS:-(none)}; machine: $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ)"
for c in tdc st-tdc; do
  "$bin" launch ${LAUNCH_ARGS:-} --clock lockstep --controller "$c" --duration "$duration" --log-dir "$out/logs" >"$out/lockstep-$c.txt" 2>&1
done
for i in $(seq 1 "$runs"); do
  for c in tdc st-tdc; do
    "$bin" launch ${LAUNCH_ARGS:-} --controller "$c" --duration "$duration" --log-dir "$out/logs" >"$out/rt-$c-$i.txt" 2>"$out/rt-$c-$i.err"
    echo $? >"$out/rt-$c-$i.rc"
  done
done
python3 - "$out" "$runs" <<'PY'
import re, sys, pathlib
out, runs = pathlib.Path(sys.argv[1]), int(sys.argv[2])
def table(text):
    rows = {}
    for l in text.splitlines():
        m = re.match(r"^\s+([rl]_\w+_pitch)\s+([0-9.]+) \(", l)
        if m:
            rows[m.group(1)] = float(m.group(2))
    return rows
def count(text, what):
    m = re.search(r"(\d+) " + what, text)
    return int(m.group(1)) if m else 0
joints = None
print()
for c in ["tdc", "st-tdc"]:
    lock = table((out / f"lockstep-{c}.txt").read_text())
    joints = list(lock)
    print(f"{c}: lockstep RMS after 0.5 s [1e-3 deg]: " + " / ".join(f"{lock[j]:.3f}" for j in joints))
print()
print("| run | controller | RMS ≥ 0.5 s [10⁻³ deg], per joint (× lockstep) | worst ratio | quick stops | bus stalls | deadline misses | exit |")
print("|---|---|---|---|---|---|---|---|")
for i in range(1, runs + 1):
    for c in ["tdc", "st-tdc"]:
        text = (out / f"rt-{c}-{i}.txt").read_text()
        rc = (out / f"rt-{c}-{i}.rc").read_text().strip()
        lock = table((out / f"lockstep-{c}.txt").read_text())
        rt = table(text)
        if not rt:
            err = (out / f"rt-{c}-{i}.err").read_text().strip().splitlines()
            print(f"| {i} | {c} | no table: {err[-1] if err else '?'} | | | | | {rc} |")
            continue
        cells = " ".join(f"{rt[j]:.2f} (×{rt[j]/lock[j]:.2f})" for j in lock)
        worst = max(rt[j] / lock[j] for j in lock)
        m = re.search(r"missed deadlines (\d+)", text)
        print(f"| {i} | {c} | {cells} | {worst:.2f} | {count(text, 'quick stops')} | {text.count('kind=BusStall')} | {m.group(1) if m else '?'} | {rc} |")
PY
