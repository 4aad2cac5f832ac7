#!/usr/bin/env python3
"""What ran on the emulators' CPU in every steady-state cycle no joint answered (issue 14.4).

  bench/trace_silent.py SESSION CPU_REPORT [RTMASTER]

SESSION is a realtime `launch` session traced by bench/trace-silent.sh; CPU_REPORT is
`trace-cmd report -t --cpu N` of that CPU, recorded on the monotonic clock (`-C mono`), so its
times compare with the session's deadlines (`start_mono_ns + scheduled_ns`). For each ZERO cycle k
of the steady state (`rtmaster inspect --json`'s `wkc_steady`, daemon/src/inspect/wkc.rs) the
window is [deadline of k−1, deadline of k + ½ period]: frame k−1 went out just after the first
instant, its replies were judged at the second. Printed per window: each task that held the CPU
longer than 50 µs in it (comm, pid, priority, how long), the system calls those tasks were in,
the kernel timers (timer_list functions) and work items that ran, the emulators' (SCHED_FIFO,
the trace's prio < 100) first run after the frame, and the longest stretch with no event at all
on the CPU (not even the timer interrupt: the vCPU did not run, or its interrupt was not
delivered). Then the gaps between silent cycles. Markdown.
"""

import collections
import csv
import json
import re
import subprocess
import sys
import tempfile
import pathlib

ZERO, INCOMPLETE, COMPLETE = 0, 1, 2
LINE = re.compile(r"^\s*(.+?)-(\d+)\s+\[(\d+)\]\s+(?:\S+\s+)?(\d+\.\d+):\s+([\w:]+):\s*(.*)$")
# x86_64 numbers of the calls seen in these traces; others print as NR n.
SYSCALLS = {0: "read", 1: "write", 3: "close", 7: "poll", 8: "lseek", 9: "mmap", 10: "mprotect",
            11: "munmap", 12: "brk", 13: "rt_sigaction", 14: "rt_sigprocmask", 16: "ioctl",
            17: "pread64", 18: "pwrite64", 19: "readv", 20: "writev", 21: "access", 23: "select",
            24: "sched_yield", 28: "madvise", 35: "nanosleep", 39: "getpid", 44: "sendto",
            45: "recvfrom", 46: "sendmsg", 47: "recvmsg", 56: "clone", 59: "execve", 61: "wait4",
            62: "kill", 72: "fcntl", 73: "flock", 74: "fsync", 75: "fdatasync", 76: "truncate",
            77: "ftruncate", 78: "getdents", 79: "getcwd", 82: "rename", 83: "mkdir", 87: "unlink",
            89: "readlink", 96: "gettimeofday", 98: "getrusage", 102: "getuid", 149: "mlock",
            151: "mlockall", 157: "prctl", 186: "gettid", 202: "futex", 203: "sched_setaffinity",
            204: "sched_getaffinity", 217: "getdents64", 228: "clock_gettime", 230: "clock_nanosleep",
            232: "epoll_wait", 233: "epoll_ctl", 247: "waitid", 257: "openat", 262: "newfstatat",
            270: "pselect6", 271: "ppoll", 281: "epoll_pwait", 284: "eventfd", 290: "eventfd2",
            291: "epoll_create1", 293: "pipe2", 302: "prlimit64", 318: "getrandom", 319: "memfd_create",
            332: "statx", 334: "rseq", 435: "clone3", 439: "faccessat2", 441: "epoll_pwait2"}


def inspect(rtmaster, session):
    summary = json.loads(subprocess.run([rtmaster, "inspect", session, "--json"], check=True,
                                        capture_output=True, text=True).stdout)
    with tempfile.TemporaryDirectory() as d:
        out = pathlib.Path(d) / "timing.csv"
        subprocess.run([rtmaster, "inspect", session, "--csv", str(out), "--topic",
                        "/rtmaster/cycle_timing"], check=True, capture_output=True)
        rows = sorted(csv.DictReader(out.open()), key=lambda r: int(r["cycle"]))
    return summary, rows


def parse(report):
    """(t_ns, comm, pid, event, args) per line of the report."""
    events = []
    for line in open(report, errors="replace"):
        m = LINE.match(line)
        if m:
            comm, pid, _cpu, ts, ev, args = m.groups()
            sec, frac = ts.split(".")
            t = int(sec) * 1_000_000_000 + int(frac.ljust(9, "0")[:9])
            events.append((t, comm.strip(), int(pid), ev.split(":")[-1], args))
    return events


def segments(events):
    """Who ran when: (start, end, comm, pid, prio) from sched_switch."""
    out, cur = [], None
    for t, _comm, _pid, ev, args in events:
        if ev != "sched_switch":
            continue
        m = re.search(r"next_comm=(.+?) next_pid=(\d+) next_prio=(\d+)", args)
        if not m:
            continue
        if cur:
            out.append((cur[0], t, *cur[1:]))
        cur = (t, m.group(1), int(m.group(2)), int(m.group(3)))
    return out


def syscall_spans(events):
    """(enter, exit, pid, comm, name) of every system call seen entering and leaving."""
    open_calls, spans = {}, []
    for t, comm, pid, ev, args in events:
        if ev == "sys_enter":
            m = re.match(r"NR (\d+)", args)
            if m:
                open_calls[pid] = (t, int(m.group(1)), comm)
        elif ev == "sys_exit" and pid in open_calls:
            t0, nr, c = open_calls.pop(pid)
            spans.append((t0, t, pid, c, SYSCALLS.get(nr, f"NR {nr}")))
    return spans


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    session, report = sys.argv[1], sys.argv[2]
    here = pathlib.Path(__file__).resolve().parent
    rtmaster = sys.argv[3] if len(sys.argv) > 3 else str(here.parent / "target/release/rtmaster")
    summary, rows = inspect(rtmaster, session)
    meta = summary["metadata"]
    wall_to_mono = int(meta["start_mono_ns"]) - int(meta["start_wall_ns"])
    period_ns = int(1e9 / float(meta["rate_hz"]))
    steady_from = summary["wkc_steady"]["from_cycle"] if "wkc_steady" in summary else next(
        (int(r["cycle"]) for r in rows if int(r["wkc_verdict"]) == COMPLETE), None)  # older build
    silent = [(int(r["cycle"]), int(r["stamp_ns"]) + wall_to_mono) for r in rows
              if steady_from is not None and int(r["cycle"]) >= steady_from
              and int(r["wkc_verdict"]) == ZERO]
    events = parse(report)
    segs = segments(events)
    spans = syscall_spans(events)
    lo = events[0][0] if events else 0
    hi = events[-1][0] if events else 0
    print(f"session {session}: {len(rows)} cycles, steady state from cycle {steady_from}, "
          f"{len(silent)} ZERO cycles in it; trace {len(events)} events, "
          f"{(hi - lo) * 1e-9:.2f} s\n")
    gaps = [(b[0] - a[0], (b[1] - a[1]) * 1e-9) for a, b in zip(silent, silent[1:])]
    if gaps:
        print("gaps between silent cycles (cycles, s): "
              + ", ".join(f"{c} ({s:.3f})" for c, s in gaps) + "\n")
    holders = collections.Counter()
    for k, t_k in silent:
        w0, w1 = t_k - period_ns, t_k + period_ns // 2
        if w0 < lo or w1 > hi:
            print(f"## cycle {k}: outside the trace\n")
            continue
        print(f"## cycle {k} (deadline {t_k * 1e-9:.6f} s mono): window "
              f"{w0 * 1e-9:.6f} .. {w1 * 1e-9:.6f}")
        for s, e, comm, pid, prio in segs:
            a, b = max(s, w0), min(e, w1)
            if b - a > 50_000:
                calls = [f"{name} {(x1 - x0) / 1000:.0f} µs" for x0, x1, p, _c, name in spans
                         if p == pid and x0 < b and x1 > a and x1 - x0 > 20_000]
                print(f"- {comm}-{pid} prio {prio}: {(b - a) / 1000:.0f} µs on CPU "
                      f"(from {(a - w0) / 1000:.0f} µs){'; in ' + ', '.join(calls) if calls else ''}")
                if prio >= 100:
                    holders[comm] += 1
        first_fifo = next((s for s, _e, _c, _p, prio in segs if s >= w0 and prio < 100), None)
        if first_fifo is not None:
            print(f"- first SCHED_FIFO task ran {(first_fifo - w0) / 1000:.0f} µs after the "
                  "deadline of k−1")
        kern = collections.Counter()
        inside = [e for e in events if w0 <= e[0] <= w1]
        stamps = [w0] + [e[0] for e in inside] + [w1]
        gap, at = max((b - a, a) for a, b in zip(stamps, stamps[1:]))
        ticks = sum(1 for e in inside if e[3] == "local_timer_entry")
        print(f"- longest stretch without any event on the CPU: {gap / 1000:.0f} µs from "
              f"{(at - w0) / 1000:.0f} µs; local timer interrupts in the window: {ticks}")
        for t, _comm, _pid, ev, args in inside:
            if True:
                if ev == "timer_expire_entry":
                    m = re.search(r"function=(\S+)", args)
                    kern["timer " + (m.group(1) if m else "?")] += 1
                elif ev == "workqueue_execute_start":
                    m = re.search(r"function (\S+)", args)
                    kern["work " + (m.group(1) if m else "?")] += 1
                elif ev == "softirq_entry":
                    m = re.search(r"action=(\w+)", args)
                    kern["softirq " + (m.group(1) if m else "?")] += 1
        if kern:
            print("- kernel: " + ", ".join(f"{n}×{c}" for n, c in sorted(kern.items())))
        print()
    # Every wake-up of a SCHED_FIFO task on this CPU while another task ran: how long that task
    # kept the CPU before switching (the kernel does not preempt it in kernel code).
    delays = collections.defaultdict(list)
    woken_at, cur_prio, in_call = None, None, {}
    steady_ns = next((int(r["stamp_ns"]) + wall_to_mono for r in rows
                      if int(r["cycle"]) == steady_from), lo)
    end_ns = int(rows[-1]["stamp_ns"]) + wall_to_mono if rows else hi
    for t, comm, pid, ev, args in events:
        if not steady_ns <= t <= end_ns:
            continue
        if ev == "sys_enter":
            m = re.match(r"NR (\d+)", args)
            in_call[pid] = SYSCALLS.get(int(m.group(1)), m.group(0)) if m else "?"
        elif ev == "sys_exit":
            in_call.pop(pid, None)
        elif ev == "sched_wakeup" and woken_at is None and (cur_prio or 0) >= 100:
            m = re.search(r"prio=(\d+)", args)
            if m and int(m.group(1)) < 100:
                woken_at = (t, comm, in_call.get(pid, "no system call"))
        elif ev == "sched_switch":
            if woken_at is not None:
                delays[woken_at[1]].append((t - woken_at[0], woken_at[2], woken_at[0]))
                woken_at = None
            m = re.search(r"next_prio=(\d+)", args)
            cur_prio = int(m.group(1)) if m else None
    print("\nSteady state: SCHED_FIFO wake-up → switch while a SCHED_OTHER task ran, by that task "
          "(count, p99, max µs, where the longest three were; tasks with a max above 100 µs; "
          "'no system call': a page fault, a kernel thread, or the vCPU not running):")
    for comm, d in sorted(delays.items(), key=lambda kv: -max(kv[1])[0]):
        d.sort()
        if d[-1][0] > 100_000:
            worst = ", ".join(f"{x / 1000:.0f} µs in {c} at {at * 1e-9:.4f}" for x, c, at in d[-3:][::-1])
            print(f"- {comm}: {len(d)}, {d[int(0.99 * (len(d) - 1))][0] / 1000:.0f}, "
                  f"{d[-1][0] / 1000:.0f} ({worst})")
    if holders:
        print("SCHED_OTHER tasks holding the CPU > 50 µs in silent windows: "
              + ", ".join(f"{c} ({n})" for c, n in holders.most_common()))


if __name__ == "__main__":
    main()
