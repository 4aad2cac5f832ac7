#!/usr/bin/env python3
"""Wall-clock and CPU time of `rtmaster sim`, alternating binaries (ABAB...), with the load stated.

  sim_speed.py [--pairs N] [--log] [--json] BINARY [BINARY ...] [-- SIM ARGS ...]

Runs `BINARY sim --no-log ARGS` (with `--log`: writing both MCAP sessions into a temporary folder,
removed afterwards) for every binary in turn, N rounds, and prints per binary the median and the
range (min–max) of the wall time and of the CPU time (user + sys of the process, from wait4), and
the load average (/proc/loadavg, 1 min) before the first and after the last run. The default
arguments are the paper's experiment: 24 s of both legs with both controllers, scenario `paper`.

A benchmark, not a test: figures go into docs (README's speed line, issue notes), never into
assertions. Compare binaries only within one invocation: the machine's state is what it is.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time


def loadavg():
    with open("/proc/loadavg") as f:
        return float(f.read().split()[0])


def run_once(binary, sim_args, log):
    with tempfile.TemporaryDirectory(prefix="sim_speed_") as tmp:
        cmd = [binary, "sim", *sim_args]
        cmd += ["--log-dir", tmp] if log else ["--no-log"]
        t0 = time.perf_counter()
        p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=tmp)
        _, status, ru = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        err = p.stderr.read().decode(errors="replace")
        p.stderr.close()
        if os.waitstatus_to_exitcode(status) != 0:
            sys.exit(f"{' '.join(cmd)} failed ({status}): {err}")
        return wall, ru.ru_utime + ru.ru_stime


def summary(xs):
    return {"median": statistics.median(xs), "min": min(xs), "max": max(xs), "n": len(xs)}


def main():
    argv = sys.argv[1:]
    sim_args = []
    if "--" in argv:
        i = argv.index("--")
        argv, sim_args = argv[:i], argv[i + 1 :]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=5, help="rounds over all binaries (default 5)")
    ap.add_argument("--log", action="store_true", help="write the MCAP sessions (default --no-log)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("binaries", nargs="+")
    a = ap.parse_args(argv)
    binaries = [os.path.abspath(b) for b in a.binaries]
    # One unmeasured run each: page cache, first-touch of the binaries.
    for b in binaries:
        run_once(b, sim_args, a.log)
    load_before = loadavg()
    walls = {b: [] for b in binaries}
    cpus = {b: [] for b in binaries}
    for _ in range(a.pairs):
        for b in binaries:
            w, c = run_once(b, sim_args, a.log)
            walls[b].append(w)
            cpus[b].append(c)
    load_after = loadavg()
    result = {
        "command": f"BINARY sim {' '.join(sim_args)} {'--log-dir TMP' if a.log else '--no-log'}",
        "load_1min_before": load_before,
        "load_1min_after": load_after,
        "ncpu": os.cpu_count(),
        "binaries": {
            b: {"wall_s": summary(walls[b]), "cpu_s": summary(cpus[b]), "wall_runs": walls[b],
                "cpu_runs": cpus[b]}
            for b in binaries
        },
    }
    if a.json:
        json.dump(result, sys.stdout, indent=2)
        print()
        return
    print(f"{result['command']}: {a.pairs} rounds, alternated; load (1 min) {load_before:.2f} before, "
          f"{load_after:.2f} after, {os.cpu_count()} CPUs")
    for b in binaries:
        w, c = summary(walls[b]), summary(cpus[b])
        print(f"  {b}: wall median {w['median']*1e3:.1f} ms ({w['min']*1e3:.1f}–{w['max']*1e3:.1f}), "
              f"CPU (user+sys) median {c['median']*1e3:.1f} ms ({c['min']*1e3:.1f}–{c['max']*1e3:.1f})")


if __name__ == "__main__":
    main()
