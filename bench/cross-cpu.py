#!/usr/bin/env python3
"""Is rtmaster's extra wake-up latency its own, or the other vCPU's? (issue 14.2)

  sudo bench/cross-cpu.py RTMASTER [--pairs 3] [--seconds 10] [--config FILE]

Every figure is a wake-up on CPU 1 at SCHED_FIFO 80, 1 kHz, measured in one session, the variants
rotated round by round (ABCD ABCD ...):

  ct-alone         cyclictest on CPU 1, nothing else running: the machine's floor
  ct-polled        cyclictest on CPU 1 with a SCHED_IDLE busy loop on CPUs 0 and 1 (`chrt -i 0`), so
                   that no CPU halts between wake-ups: the floor rtmaster's idle pollers
                   (`realtime.idle_poll`) aim at on a kernel without a cpuidle driver (shared/rt/src/idle_poll.rs)
  ct-two-aligned   cyclictest with a second thread on CPU 0 whose timer fires at the same instants
                   (`-t 2 -a 0,1 --aligned=0`): what a simultaneous timer on the other vCPU costs
  ct-beside-rig    cyclictest on CPU 1 while a whole `rtmaster launch` (master AND emulators moved
                   to CPU 0) runs on the other vCPU: what rtmaster's work there costs CPU 1
  rtmaster         `rtmaster launch`, the master on CPU 1, the emulators on CPU 0: the master's
                   own wake-up, from `rtmaster inspect --json`
  rtmaster-polled  the same with `realtime.idle_poll = true`: SCHED_IDLE pollers on CPUs 0 and 1
  rtmaster-emu1    `rtmaster launch`, the master and the emulators on CPU 1 (`emulator_cpu = 1`)

If `rtmaster` ≈ `ct-beside-rig` > `ct-alone`, the master's extra latency is not in its own wake
path but in what runs at the same time on the other vCPU; cyclictest suffers it too.
"""

import argparse
import json
import os
import pathlib
import re
import subprocess
import sys
import tempfile
import time

BENCH = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))
from summarize import percentile_from_hist  # noqa: E402  (one percentile rule for all benches)


def hist_columns(text):
    """cyclictest -h output with one column per thread -> list of (counts, overflow, max_us)."""
    rows = {}
    overflows, maxes = [], []
    for line in text.splitlines():
        line = line.strip()
        if line.startswith("# Histogram Overflows:"):
            overflows = [int(w) for w in line.split(":", 1)[1].split()]
        elif line.startswith("# Max Latencies:"):
            maxes = [int(w) for w in line.split(":", 1)[1].split()]
        elif line and line[0].isdigit():
            f = line.split()
            rows[int(f[0])] = [int(x) for x in f[1:]]
    n = max(len(v) for v in rows.values())
    width = max(rows) + 1
    cols = []
    for t in range(n):
        counts = [rows.get(us, [0] * n)[t] for us in range(width)]
        cols.append((counts, overflows[t] if t < len(overflows) else 0, maxes[t] if t < len(maxes) else None))
    return cols


def figures(counts, overflow, max_us):
    pct = [percentile_from_hist(counts, overflow, q) for q in (0.5, 0.99, 0.999)]
    return {"p50": pct[0], "p99": pct[1], "p99_9": pct[2], "max": max_us, "samples": sum(counts) + overflow}


def cyclictest(work, name, seconds, threads):
    hist = work / f"{name}.hist"
    loops = int(seconds * 1000)
    cmd = ["cyclictest", "-m", "-p", "80", "-i", "1000", "-l", str(loops), "-q", "-h", "20000",
           f"--histfile={hist}"]
    cmd += ["-a", "1"] if threads == 1 else ["-t", "2", "-a", "0,1", "--aligned=0"]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    cols = hist_columns(hist.read_text())
    return figures(*cols[-1])  # the thread on CPU 1 is the last column


def polled(run):
    """Run `run()` with a SCHED_IDLE busy loop on CPUs 0 and 1 (what rtmaster's idle pollers do)."""
    spinners = [subprocess.Popen(["chrt", "-i", "0", "taskset", "-c", str(cpu), "sh", "-c", "while :; do :; done"])
                for cpu in (0, 1)]
    try:
        return run()
    finally:
        for s in spinners:
            s.kill()
            s.wait()


def config_with(base, work, master_cpu, emulator_cpu, idle_poll=False):
    text = pathlib.Path(base).read_text()
    text = re.sub(r"(?m)^idle_poll = \w+", f"idle_poll = {str(idle_poll).lower()}", text)
    text = re.sub(r"(?m)^master_cpu = \d+", f"master_cpu = {master_cpu}", text)
    text = re.sub(r"(?m)^emulator_cpu = \d+", f"emulator_cpu = {emulator_cpu}", text)
    out = work / f"cfg-m{master_cpu}-e{emulator_cpu}-p{int(idle_poll)}.toml"
    out.write_text(text)
    return out


def launch(rtmaster, cfg, logs, seconds, env=None):
    return subprocess.Popen([rtmaster, "launch", "--config", str(cfg), "--log-dir", str(logs),
                             "--controller", "tdc", "--duration", str(seconds)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=None if env is None else {**os.environ, **env})


def rtmaster_run(rtmaster, cfg, work, name, seconds, env=None):
    logs = work / name
    p = launch(rtmaster, cfg, logs, seconds, env)
    out, _ = p.communicate()
    if p.returncode != 0:
        raise SystemExit(f"{name}: rtmaster launch exited {p.returncode}:\n{out[-2000:]}")
    session = sorted(logs.iterdir())[-1]
    doc = json.loads(subprocess.run([rtmaster, "inspect", str(session), "--json"], check=True,
                                    capture_output=True, text=True).stdout)
    w = {k: round(v, 1) for k, v in doc["wake_latency_us"].items() if isinstance(v, (int, float))}
    return {"p50": w["p50"], "p99": w["p99"], "p99_9": w["p99_9"], "max": w["max"],
            "samples": doc.get("cycles_logged"), "round_trip_p50": round(doc["round_trip_us"]["p50"], 1),
            "wkc_incomplete_zero": f'{doc.get("wkc_incomplete")}/{doc.get("wkc_zero")}'}


def beside_rig(rtmaster, cfg, work, name, seconds):
    # The rig needs ~1-2 s to start its joints; cyclictest measures only while it runs.
    p = launch(rtmaster, cfg, work / name, seconds + 5)
    time.sleep(3)
    try:
        return cyclictest(work, name, seconds, 1)
    finally:
        out, _ = p.communicate()
        if p.returncode != 0:
            print(f"warning: {name}: the rig beside cyclictest exited {p.returncode}", file=sys.stderr)


def loadavg():
    return pathlib.Path("/proc/loadavg").read_text().split()[0]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("rtmaster")
    ap.add_argument("--pairs", type=int, default=3, help="rounds of the four variants")
    ap.add_argument("--seconds", type=float, default=10)
    ap.add_argument("--config", default=str(BENCH / "configs" / "six-joints-1khz.toml"))
    ap.add_argument("--variants", default="ct-alone,ct-polled,rtmaster,rtmaster-polled")
    a = ap.parse_args()
    rtmaster = str(pathlib.Path(a.rtmaster).resolve())
    rows = []
    with tempfile.TemporaryDirectory(prefix="cross-cpu-") as tmp:
        work = pathlib.Path(tmp)
        rig_on_cpu0 = config_with(a.config, work, 0, 0)
        master_on_cpu1 = config_with(a.config, work, 1, 0)
        all_on_cpu1 = config_with(a.config, work, 1, 1)
        polled_rig = config_with(a.config, work, 1, 0, True)
        for r in range(1, a.pairs + 1):
            for variant in a.variants.split(","):
                name = f"{variant}-{r}"
                la = loadavg()
                if variant == "ct-alone":
                    f = cyclictest(work, name, a.seconds, 1)
                elif variant == "ct-polled":
                    f = polled(lambda: cyclictest(work, name, a.seconds, 1))
                elif variant == "ct-two-aligned":
                    f = cyclictest(work, name, a.seconds, 2)
                elif variant == "ct-beside-rig":
                    f = beside_rig(rtmaster, rig_on_cpu0, work, name, a.seconds)
                elif variant == "rtmaster":
                    f = rtmaster_run(rtmaster, master_on_cpu1, work, name, a.seconds)
                elif variant == "rtmaster-polled":
                    f = rtmaster_run(rtmaster, polled_rig, work, name, a.seconds)
                elif variant == "rtmaster-emu1":
                    f = rtmaster_run(rtmaster, all_on_cpu1, work, name, a.seconds)
                else:
                    raise SystemExit(f"unknown variant {variant!r}")
                f.update(variant=variant, round=r, load=la)
                rows.append(f)
                print(json.dumps(f), flush=True)
    print()
    print("| run | round | wake-up on CPU 1 p50 / p99 / p99.9 / max (µs) | p50 / ct-alone's | round trip p50 (µs) | WKC incomplete/zero | load before |")
    print("|---|---|---|---|---|---|---|")
    alone = {r["round"]: r for r in rows if r["variant"] == "ct-alone"}
    for r in rows:
        base = alone.get(r["round"], {}).get("p50")
        ratio = f"{r['p50'] / base:.2f}" if base else "-"
        print(f"| {r['variant']} | {r['round']} | {r['p50']} / {r['p99']} / {r['p99_9']} / {r['max']} | {ratio} | {r.get('round_trip_p50', '')} | {r.get('wkc_incomplete_zero', '')} | {r['load']} |")


if __name__ == "__main__":
    main()
