#!/usr/bin/env python3
"""Summarise bench/trace-wakeup.sh's ftrace text of the RT CPU (monotonic trace clock): per RT
wake-up, the idle state the CPU was in when its timer interrupt came, the time from the sleep's
programmed expiry (hrtimer_start expires=) to the interrupt's entry, and from there to the RT thread
running.

The RT thread is recognised by its kernel priority in sched_switch (SCHED_FIFO 80 prints prio=19).
Usage: trace_wakeup.py TRACE... (one markdown table row per file)."""
import re
import sys

LINE = re.compile(r"^\s*(?P<task>.+?)-(?P<pid>\d+)\s+\[(?P<cpu>\d+)\]\s+\S+\s+(?P<ts>\d+\.\d+):\s+(?P<ev>\w+):\s+(?P<rest>.*)$")
IDLE_NAMES = {0: "POLL", 1: "haltpoll (HLT)"}
EXIT = 4294967295


def pct(xs, p):
    if not xs:
        return float("nan")
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(p * len(xs)))]


def summarise(path, rt_prio="19"):
    idle_state = None  # state the CPU is in, None when running
    last_idle_entered = None
    last_irq_ts = None
    state_at_irq = None
    expires = {}  # hrtimer -> programmed expiry (s, monotonic) of hrtimer_wakeup timers
    last_expiry = None  # expiry of the latest hrtimer_wakeup timer that fired
    wakeups = []  # (state at irq, expiry -> irq µs, irq -> switch µs)
    for line in open(path, errors="replace"):
        m = LINE.match(line)
        if not m:
            continue
        ts = float(m["ts"])
        ev, rest = m["ev"], m["rest"]
        if ev == "hrtimer_start" and "function=hrtimer_wakeup" in rest:
            t = re.search(r"hrtimer=(\w+)", rest).group(1)
            expires[t] = int(re.search(r"expires=(\d+)", rest).group(1)) / 1e9
        elif ev == "hrtimer_expire_entry" and "function=hrtimer_wakeup" in rest:
            t = re.search(r"hrtimer=(\w+)", rest).group(1)
            last_expiry = expires.pop(t, None)
        elif ev == "cpu_idle":
            st = int(re.search(r"state=(\d+)", rest).group(1))
            if st == EXIT:
                idle_state = None
            else:
                idle_state = st
                last_idle_entered = st
        elif ev == "local_timer_entry":
            last_irq_ts = ts
            state_at_irq = "busy" if idle_state is None and m["pid"] != "0" else IDLE_NAMES.get(
                last_idle_entered if idle_state is None else idle_state, "other")
        elif ev == "sched_switch":
            nm = re.search(r"next_prio=(\d+)", rest)
            if nm and nm.group(1) == rt_prio and last_irq_ts is not None:
                delivery = (last_irq_ts - last_expiry) * 1e6 if last_expiry is not None else None
                wakeups.append((state_at_irq, delivery, (ts - last_irq_ts) * 1e6))
                last_irq_ts = None
                last_expiry = None
    return wakeups


def main():
    print("| run | RT wake-ups | slept in HLT (haltpoll) | slept in POLL | CPU busy "
          "| expiry → irq entry p50 / p99 µs | irq entry → RT running p50 / p99 µs |")
    print("|---|---|---|---|---|---|---|")
    for path in sys.argv[1:]:
        w = summarise(path)
        n = len(w) or 1
        by = lambda s: sum(1 for x in w if x[0] == s)
        dl = [x[1] for x in w if x[1] is not None]
        lat = [x[2] for x in w]
        name = path.rsplit("/", 1)[-1].removesuffix(".trace")
        print(f"| {name} | {len(w)} | {100*by('haltpoll (HLT)')/n:.1f} % | {100*by('POLL')/n:.1f} % | "
              f"{100*by('busy')/n:.1f} % | {pct(dl, .5):.1f} / {pct(dl, .99):.1f} "
              f"| {pct(lat, .5):.1f} / {pct(lat, .99):.1f} |")


if __name__ == "__main__":
    main()
