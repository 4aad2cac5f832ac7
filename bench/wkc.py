#!/usr/bin/env python3
"""The working counter of one realtime session, start-up counted apart (issue 14.4).

  bench/wkc.py SESSION [RTMASTER [SPIKES]]    default RTMASTER: target/release/rtmaster

The split is `rtmaster inspect --json`'s `wkc_steady` (daemon/src/inspect/wkc.rs, the one rule
`launch`'s and `run`'s summaries and `inspect` use): `launch` starts the emulators after the bus
exists, while the loop already runs, so the first cycles are ZERO or INCOMPLETE by construction.

- start-up: the cycles before the first COMPLETE one (every joint answered one frame together),
  reported, not hidden;
- steady state: every cycle from there to the end, shutdown included.

This script takes `wkc_steady.from_cycle` from inspect and only classes the steady-state misses,
reading the session's /rtmaster/cycle_timing topic (`rtmaster inspect SESSION --csv FILE --topic
/rtmaster/cycle_timing`); its counts equal inspect's (checked below: it exits 1 if not).

Each steady-state miss (INCOMPLETE or ZERO) is classed by what the master itself saw around it:
`stall` if a wake-up of the RT thread within 2 cycles before it was at least half a period late
(the RT CPU stalled: the reply to the frame before could not be judged in time, or the frame went
out late), `other` if not. The master's wake-up lateness is the same measurement cyclictest makes
(true lateness, issue 14.1). SPIKES, if given, is the output of a cyclictest that ran at the same
time on the emulators' CPU with `--spike=US` (lines `T: 0 Spike: LAT: TS: MONO_US`, bench/cycle-ab.sh
runs it): a miss within 2 cycles after such a late wake-up of that CPU counts as `stall` too.
Prints one JSON object.
"""

import csv
import json
import pathlib
import re
import subprocess
import sys
import tempfile

ZERO, INCOMPLETE, COMPLETE = 0, 1, 2


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    session = sys.argv[1]
    here = pathlib.Path(__file__).resolve().parent
    rtmaster = sys.argv[2] if len(sys.argv) > 2 else str(here.parent / "target/release/rtmaster")
    with tempfile.TemporaryDirectory() as d:
        out = pathlib.Path(d) / "timing.csv"
        subprocess.run([rtmaster, "inspect", session, "--csv", str(out), "--topic",
                        "/rtmaster/cycle_timing"], check=True, capture_output=True)
        rows = list(csv.DictReader(out.open()))
    rows.sort(key=lambda r: int(r["cycle"]))
    spikes = []  # (start, end) of each late wake-up of the emulators' CPU, CLOCK_MONOTONIC ns
    if len(sys.argv) > 3:
        for line in open(sys.argv[3]):
            m = re.search(r"Spike:\s+(\d+): TS:\s+(\d+)", line)
            if m:
                lat_ns, ts_ns = int(m.group(1)) * 1000, int(m.group(2)) * 1000
                spikes.append((ts_ns - lat_ns, ts_ns))
    summary = json.loads(subprocess.run([rtmaster, "inspect", session, "--json"], check=True,
                                        capture_output=True, text=True).stdout)
    meta = summary["metadata"]
    if "wkc_steady" not in summary:
        sys.exit(f"wkc.py: {rtmaster} inspect has no wkc_steady (older build): pass a newer RTMASTER")
    split = summary["wkc_steady"]
    wall_to_mono = int(meta["start_mono_ns"]) - int(meta["start_wall_ns"])
    period_us = None
    cycles = [int(r["cycle"]) for r in rows]
    if len(cycles) > 1:
        stamps = [int(r["stamp_ns"]) for r in rows[:50]]
        steps = [(b - a) / (cb - ca) for a, b, ca, cb in zip(stamps, stamps[1:], cycles, cycles[1:])
                 if cb > ca]
        period_us = sorted(steps)[len(steps) // 2] / 1000 if steps else None
    verdicts = [int(r["wkc_verdict"]) for r in rows]
    wake = [float(r["wake_latency_us"]) for r in rows]
    from_cycle = split["from_cycle"]
    first = next((i for i, k in enumerate(cycles) if k == from_cycle), len(rows))
    startup = verdicts[:first]
    steady = verdicts[first:]
    misses = {"stall": 0, "other": 0}
    other_cycles = []
    for i in range(first, len(rows)):
        if verdicts[i] == COMPLETE:
            continue
        lo = max(first, i - 2)
        stalled = period_us is not None and any(w >= period_us / 2 for w in wake[lo:i + 1])
        if not stalled and spikes and period_us is not None:
            t = int(rows[i]["stamp_ns"]) + wall_to_mono
            t0 = t - int(3 * period_us * 1000)
            stalled = any(a <= t and b >= t0 for a, b in spikes)
        misses["stall" if stalled else "other"] += 1
        if not stalled and len(other_cycles) < 20:
            other_cycles.append(cycles[i])
    n = len(steady)
    if [steady.count(ZERO), steady.count(INCOMPLETE), steady.count(COMPLETE)] != \
            [split["zero"], split["incomplete"], split["complete"]]:
        sys.exit(f"wkc.py: the cycle_timing rows disagree with inspect's wkc_steady {split}")
    print(json.dumps({
        "session": session,
        "period_us": period_us,
        "cycles": len(rows),
        "startup": {"cycles": len(startup), "zero": startup.count(ZERO),
                    "incomplete": startup.count(INCOMPLETE)},
        "steady": {"cycles": n, "complete": steady.count(COMPLETE),
                   "incomplete": steady.count(INCOMPLETE), "zero": steady.count(ZERO),
                   "complete_pct": round(100 * steady.count(COMPLETE) / n, 3) if n else None,
                   "misses_after_a_stall": misses["stall"], "misses_other": misses["other"],
                   "other_cycles": other_cycles},
        "emulator_cpu_spikes": len(spikes),
        "all_cycles_complete_pct": round(100 * verdicts.count(COMPLETE) / len(rows), 3)
        if rows else None,
    }))


if __name__ == "__main__":
    main()
