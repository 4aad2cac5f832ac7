#!/usr/bin/env bash
# bench/logger-ab.sh: the logger's cost, two rtmaster builds alternated (ABAB…) in the same machine
# state (issue 14.6). Each run is a `launch` of DURATION_S seconds with CONTROLLER and each
# binary's own built-in configuration; the figures are the daemon's own `log:` lines: logger
# thread CPU (CLOCK_THREAD_CPUTIME_ID over the cycles written) as µs/cycle and % of a core, and
# the bytes on disk per cycle. The load average before and after every run is printed with it,
# since the shared VM's load moves the figures by ±10 % from run to run.
#
#   bench/logger-ab.sh OLD_BINARY NEW_BINARY [PAIRS=3] [DURATION_S=24] [CONTROLLER=st-tdc]
set -uo pipefail
old=${1:?old rtmaster binary}; new=${2:?new rtmaster binary}
pairs=${3:-3}; duration=${4:-24}; controller=${5:-st-tdc}
out=$(mktemp -d); trap 'rm -rf "$out"' EXIT
echo "machine: $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ)"
echo "A = $old"; echo "B = $new"; echo "$pairs pairs × $duration s, $controller"
for i in $(seq 1 "$pairs"); do
  for side in A B; do
    bin=$old; [ "$side" = B ] && bin=$new
    before=$(cut -d' ' -f1 /proc/loadavg)
    (cd "$out" && "$bin" launch --prefix "logab$$" --duration "$duration" --controller "$controller" \
      --log-dir "$out/logs" >"$out/$side-$i.txt" 2>&1)
    rc=$?
    after=$(cut -d' ' -f1 /proc/loadavg)
    echo "$before $after" >"$out/$side-$i.load"
    line=$(grep -E "B/cycle" "$out/$side-$i.txt" | sed 's/^ *//')
    cpu=$(grep -E "logger CPU" "$out/$side-$i.txt" | sed 's/^ *//')
    echo "$side run $i (exit $rc, load $before -> $after): $line; $cpu"
    rm -rf "$out/logs"
  done
done
python3 - "$out" "$pairs" <<'PY'
import re, sys, statistics, pathlib
out, pairs = pathlib.Path(sys.argv[1]), int(sys.argv[2])
def figs(side, i):
    text = (out / f"{side}-{i}.txt").read_text()
    pct = re.search(r"logger CPU ([0-9.]+) µs/cycle = ([0-9.]+) % of a core", text)
    bpc = re.search(r"([0-9.]+) B/cycle", text)
    if not (pct and bpc):
        return None
    return float(pct.group(1)), float(pct.group(2)), float(bpc.group(1))
print("\nper side: mean (min–max) over the runs")
res = {}
for s in "AB":
    v = [figs(s, i) for i in range(1, pairs + 1)]
    if any(x is None for x in v):
        print(f"{s}: a run printed no log figures (see its exit status above)"); continue
    res[s] = v
    us = [x[0] for x in v]; pct = [x[1] for x in v]; b = [x[2] for x in v]
    print(f"{s}: logger {statistics.mean(us):.2f} µs/cycle ({min(us):.2f}–{max(us):.2f}) = "
          f"{statistics.mean(pct):.3f} % of a core ({min(pct):.2f}–{max(pct):.2f}); "
          f"{statistics.mean(b):.0f} B/cycle ({min(b):.0f}–{max(b):.0f})")
if len(res) == 2:
    ratios = [b[1] / a[1] for a, b in zip(res["A"], res["B"])]
    print(f"B/A logger CPU per pair: {', '.join(f'{r:.2f}' for r in ratios)}")
PY
