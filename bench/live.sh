#!/usr/bin/env bash
# What the live view costs the RT loop (issue 15.1): default `launch` runs alternated (ABCABC…):
#   A: no live view;  B: --live with two Foxglove clients reading everything;
#   C: --live with two clients, one of them stalling (not reading) for 5 s in the middle.
# Prints one markdown row per run: RT compute p50/p99/p99.9/max and wake latency p99 (µs, from
# `inspect --json` of the run's own log), deadline misses, log drops, cycles logged and missing,
# logger CPU per cycle (the `log:` line), and what each client received and lost.
# Usage: bench/live.sh [RUNS] [DURATION_S]   (needs `npm ci --prefix tests/node` and a release build)
# CLIENT_CPU=0 bench/live.sh …  runs the clients pinned to that CPU (taskset), as a viewer on the
# housekeeping CPU or on another machine would be; unset, they float over every CPU.
set -uo pipefail
cd "$(dirname "$0")/.."
runs=${1:-2}
duration=${2:-20}
bin=target/release/rtmaster
client=tests/node/live_client.mjs
node=(node)
[ -n "${CLIENT_CPU:-}" ] && node=(taskset -c "$CLIENT_CPU" node)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
echo "machine: $(nproc) CPUs, load $(cut -d' ' -f1-3 /proc/loadavg), $(date -u +%Y-%m-%dT%H:%MZ), ${duration}-s runs, clients on CPU ${CLIENT_CPU:-any}"

run() { # mode index
  local mode=$1 i=$2 tag="$1-$2" live=()
  [ "$mode" != A ] && live=(--live 127.0.0.1:0)
  "$bin" launch --duration "$duration" --prefix "benchlive$$-$tag" --log-dir "$out/logs-$tag" "${live[@]}" \
    >"$out/$tag.txt" 2>"$out/$tag.err" &
  local pid=$!
  if [ "$mode" != A ]; then
    local url=""
    for _ in $(seq 1 300); do
      url=$(grep -o 'ws://[0-9.:]*' "$out/$tag.err" | head -1)
      [ -n "$url" ] && break
      sleep 0.1
    done
    "${node[@]}" "$client" "$url" >"$out/$tag.c1.json" 2>/dev/null &
    if [ "$mode" = C ]; then
      "${node[@]}" "$client" "$url" --stall-after 3000 --stall-ms 5000 >"$out/$tag.c2.json" 2>/dev/null &
    else
      "${node[@]}" "$client" "$url" >"$out/$tag.c2.json" 2>/dev/null &
    fi
  fi
  wait "$pid"
  echo $? >"$out/$tag.rc"
  wait
  "$bin" inspect "$out/logs-$tag"/*/ --json >"$out/$tag.json" 2>/dev/null
}

for i in $(seq 1 "$runs"); do
  for m in A B C; do run "$m" "$i"; done
done

python3 - "$out" "$runs" <<'PY'
import json, re, sys, pathlib
out, runs = pathlib.Path(sys.argv[1]), int(sys.argv[2])
names = {"A": "no live view", "B": "2 clients", "C": "2 clients, 1 stalled 5 s"}
print()
print("| run | mode | compute p50 / p99 / p99.9 / max [µs] | wake p99 [µs] | deadline misses | log drops | cycles logged (missing) | logger CPU/cycle | clients: cycles received (lost msgs) | exit |")
print("|---|---|---|---|---|---|---|---|---|---|")
for i in range(1, runs + 1):
    for m in "ABC":
        tag = f"{m}-{i}"
        rc = (out / f"{tag}.rc").read_text().strip()
        try:
            s = json.loads((out / f"{tag}.json").read_text())
        except Exception:
            print(f"| {i} | {names[m]} | no log | | | | | | | {rc} |")
            continue
        c = s["compute_us"]
        text = (out / f"{tag}.txt").read_text()
        cpu = re.search(r"logger CPU ([0-9.]+) µs/cycle", text)
        clients = []
        for k in (1, 2):
            p = out / f"{tag}.c{k}.json"
            if p.exists() and p.read_text().strip():
                j = json.loads(p.read_text())
                cyc = [x[0] for x in j["controller"]]
                lost = next((int(re.search(r"lost (\d+)", x["message"]).group(1)) for x in reversed(j["statuses"]) if "lost" in x["message"]), 0)
                clients.append(f"{len(cyc)} ({lost})")
        print(f"| {i} | {names[m]} | {c['p50']:.1f} / {c['p99']:.1f} / {c['p99_9']:.1f} / {c['max']:.1f} | "
              f"{s['wake_latency_us']['p99']:.1f} | {s['missed_deadlines_total']} | {s['log_drops_total']} | "
              f"{s['cycles_logged']} ({s['cycles_missing']}) | {cpu.group(1) + ' µs' if cpu else '?'} | "
              f"{'; '.join(clients) or '-'} | {rc} |")
PY
