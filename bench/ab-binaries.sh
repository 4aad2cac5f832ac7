#!/usr/bin/env bash
# bench/ab-binaries.sh: two rtmaster builds alternated (ABAB…) on the same machine state, for
# before/after figures of a change (issue 12's "measure before and after"). Each run is a default
# `launch` (each binary with its own built-in configuration, so an older build that lacks newer keys
# still runs) of DURATION_S seconds with CONTROLLER. While the runs last this script holds
# /dev/cpu_dma_latency at 0 itself, so a build older than the daemon's own PM QoS request
# (realtime.cpu_latency_limit_us) is measured with the same idle behaviour as a newer one.
# Prints the summary lines of every run, then the medians per binary.
#
#   bench/ab-binaries.sh OLD_BINARY NEW_BINARY [PAIRS=3] [DURATION_S=10] [CONTROLLER=tdc]
set -uo pipefail
old=${1:?old rtmaster binary}; new=${2:?new rtmaster binary}
pairs=${3:-3}; duration=${4:-10}; controller=${5:-tdc}
out=$(mktemp -d); trap 'rm -rf "$out"; exec 3>&-' EXIT
if exec 3>/dev/cpu_dma_latency 2>/dev/null; then
  printf '\x00\x00\x00\x00' >&3
  qos="held at 0 µs by this script"
else
  qos="not held (no access to /dev/cpu_dma_latency)"
fi
echo "machine: $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ); cpu_dma_latency $qos"
echo "A = $old"; echo "B = $new"; echo "$pairs pairs × $duration s, $controller"
for i in $(seq 1 "$pairs"); do
  for side in A B; do
    bin=$old; [ "$side" = B ] && bin=$new
    (cd "$out" && "$bin" launch --duration "$duration" --controller "$controller" --log-dir "$out/logs" >"$out/$side-$i.txt" 2>&1)
    echo "$side run $i (exit $?, load $(cut -d' ' -f1 /proc/loadavg)):"
    grep -E "^(wake latency|reply round trip|cycle compute|WKC)" "$out/$side-$i.txt" | sed 's/^/    /'
  done
done
python3 - "$out" "$pairs" <<'PY'
import re, sys, statistics, pathlib
out, pairs = pathlib.Path(sys.argv[1]), int(sys.argv[2])
def fig(text, label, key):
    m = re.search(label + r".*?" + key + r" ([0-9.]+)", text)
    return float(m.group(1)) if m else None
rows = [("wake p50", "wake latency", "p50"), ("wake p99", "wake latency", "p99"),
        ("compute p50", "cycle compute", "p50"), ("compute p99", "cycle compute", "p99"),
        ("round trip p50", "reply round trip", "p50"), ("round trip p99", "reply round trip", "p99")]
print("\nmedian over the runs (µs)   A        B      B/A")
for name, label, key in rows:
    v = {s: [fig((out / f"{s}-{i}.txt").read_text(), label, key) for i in range(1, pairs + 1)] for s in "AB"}
    if any(x is None for s in "AB" for x in v[s]):
        print(f"{name:<26} (missing in some run)"); continue
    a, b = statistics.median(v["A"]), statistics.median(v["B"])
    print(f"{name:<26} {a:7.1f}  {b:7.1f}  {b / a:5.2f}   A {v['A']}  B {v['B']}")
PY
