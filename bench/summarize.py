#!/usr/bin/env python3
"""Numbers for bench/jitter.sh: the one place that reads cyclictest histograms and rtmaster's JSON.

  summarize.py hist FILE [KEY=VALUE ...]      cyclictest --histfile output -> JSON percentiles (us)
  summarize.py inspect FILE [KEY=VALUE ...]   `rtmaster inspect SESSION --json` -> normalised JSON
  summarize.py table RESULTS_DIR              side-by-side markdown table of RESULTS_DIR/*.json

KEY=VALUE pairs are copied into the JSON (command line, baseline name, steal time, ...).

If `rtmaster inspect --json` names its keys differently, change RTMASTER_KEYS below and nothing else.
"""

import json
import pathlib
import re
import sys

# Normalised field -> candidate dotted paths in `rtmaster inspect SESSION --json`, first found wins.
# A dotted path walks nested objects; a key that itself contains dots is also tried whole.
# The first candidate of each list is the key `rtmaster inspect --json` uses (daemon/src/inspect).
RTMASTER_KEYS = {
    "wake_p50_us": ["wake_latency_us.p50", "timing.wake_latency_us.p50"],
    "wake_p99_us": ["wake_latency_us.p99", "timing.wake_latency_us.p99"],
    "wake_p999_us": ["wake_latency_us.p99_9", "timing.wake_latency_us.p999", "timing.wake_latency_us.p99_9"],
    "wake_max_us": ["wake_latency_us.max", "timing.wake_latency_us.max"],
    "compute_p50_us": ["compute_us.p50", "timing.compute_us.p50"],
    "compute_p99_us": ["compute_us.p99", "timing.compute_us.p99"],
    "compute_p999_us": ["compute_us.p99_9", "timing.compute_us.p999", "timing.compute_us.p99_9"],
    "compute_max_us": ["compute_us.max", "timing.compute_us.max"],
    "round_trip_p50_us": ["round_trip_us.p50", "timing.round_trip_us.p50"],
    "round_trip_p99_us": ["round_trip_us.p99", "timing.round_trip_us.p99"],
    "round_trip_p999_us": ["round_trip_us.p99_9", "timing.round_trip_us.p999", "timing.round_trip_us.p99_9"],
    "round_trip_max_us": ["round_trip_us.max", "timing.round_trip_us.max"],
    "wkc_complete": ["wkc_complete", "wkc.complete"],
    "wkc_incomplete": ["wkc_incomplete", "wkc.incomplete"],
    "wkc_zero": ["wkc_zero", "wkc.zero"],
    "deadline_misses": ["missed_deadlines_total", "deadline_misses", "timing.deadline_misses"],
    "cycles": ["cycles_logged", "cycles", "timing.cycles"],
}

# Lines of `rtmaster launch`'s own summary (its stdout, saved by jitter.sh) that the log does not
# carry: the RT thread's steady-state page faults and allocator calls.
LAUNCH_PATTERNS = {
    "page_faults_minor": r"page faults of the RT thread: (\d+) minor / \d+ major in the steady-state loop",
    "page_faults_major": r"page faults of the RT thread: \d+ minor / (\d+) major in the steady-state loop",
    "alloc_calls": r"steady-state loop over \d+ cycles: (\d+) allocator calls",
    "alloc_armed_cycles": r"steady-state loop over (\d+) cycles",
}


def from_launch_log(text):
    """The LAUNCH_PATTERNS figures found in a saved `rtmaster launch` output (None if absent)."""
    out = {}
    for field, pattern in LAUNCH_PATTERNS.items():
        m = re.search(pattern, text)
        out[field] = int(m.group(1)) if m else None
    return out


def lookup(doc, path):
    """Value at a dotted path, trying every split of the path into nested keys; None if absent."""
    if isinstance(doc, dict):
        if path in doc:
            return doc[path]
        parts = path.split(".")
        for i in range(1, len(parts)):
            head, rest = ".".join(parts[:i]), ".".join(parts[i:])
            if head in doc:
                found = lookup(doc[head], rest)
                if found is not None:
                    return found
    return None


def normalise_inspect(doc):
    out = {}
    missing = []
    for field, paths in RTMASTER_KEYS.items():
        value = next((v for v in (lookup(doc, p) for p in paths) if v is not None), None)
        out[field] = value
        if value is None:
            missing.append(field)
    out["missing_keys"] = missing
    return out


def percentile_from_hist(counts, overflow, q):
    """Smallest bucket (us) at or below which a fraction q of the samples lie; None if in overflow."""
    total = sum(counts) + overflow
    if total == 0:
        return None
    rank = q * total
    seen = 0
    for us, n in enumerate(counts):
        seen += n
        if seen >= rank:
            return us
    return None


def parse_hist(text):
    """cyclictest -h output: `USEC COUNT` lines (one thread), then `# Max Latencies:` etc."""
    counts = []
    overflow = 0
    max_us = None
    min_us = None
    avg_us = None
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            key, _, value = line[1:].partition(":")
            words = value.split()
            if not words:
                continue
            key = key.strip()
            if key == "Max Latencies":
                max_us = int(words[0])
            elif key == "Min Latencies":
                min_us = int(words[0])
            elif key == "Avg Latencies":
                avg_us = int(words[0])
            elif key == "Histogram Overflows":
                overflow = int(words[0])
            continue
        fields = line.split()
        if len(fields) >= 2 and fields[0].isdigit():
            us = int(fields[0])
            while len(counts) <= us:
                counts.append(0)
            counts[us] = int(fields[1])
    samples = sum(counts) + overflow
    range_us = len(counts)

    def pct(q):
        v = percentile_from_hist(counts, overflow, q)
        # In the overflow bucket: all we know is "at least the histogram range".
        return v if v is not None else f">={range_us}"

    return {
        "samples": samples,
        "min_us": min_us,
        "avg_us": avg_us,
        "p50_us": pct(0.50),
        "p99_us": pct(0.99),
        "p999_us": pct(0.999),
        "max_us": max_us,
        "overflows": overflow,
        "histogram_range_us": range_us,
    }


def fmt(v):
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.1f}"
    return str(v)


def ratio(a, b):
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b > 0:
        return f"{a / b:.2f}"
    return "n/a"


def table(results_dir):
    """Markdown: one cyclictest row and one rtmaster row per scenario, then ratios."""
    d = pathlib.Path(results_dir)
    # In the order the runs finished, so each rtmaster row follows the baseline it was run after.
    files = sorted(d.glob("*.json"), key=lambda p: p.stat().st_mtime)
    results = {p.stem: json.loads(p.read_text()) for p in files}
    lines = [
        "| run | wake p50 / p99 / p99.9 / max (us) | compute p50 / p99 / max (us) "
        "| round trip p50 / p99 / max (us) | WKC incomplete / zero | deadline misses "
        "| rtmaster/cyclictest p50 | p99 | steal % | RT page faults / allocator calls (steady state) | load avg before |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        if name.startswith("cyclictest-"):
            continue
        base = results.get(r.get("baseline", ""), {})
        kind = r.get("kind")
        if kind == "rtmaster" and r.get("status") == "ok":
            wake = " / ".join(fmt(r.get(k)) for k in ("wake_p50_us", "wake_p99_us", "wake_p999_us", "wake_max_us"))
            comp = " / ".join(fmt(r.get(k)) for k in ("compute_p50_us", "compute_p99_us", "compute_max_us"))
            rt = " / ".join(fmt(r.get(k)) for k in ("round_trip_p50_us", "round_trip_p99_us", "round_trip_max_us"))
            wkc = f"{fmt(r.get('wkc_incomplete'))} / {fmt(r.get('wkc_zero'))}"
            lines.append(
                f"| {name} | {wake} | {comp} | {rt} | {wkc} | {fmt(r.get('deadline_misses'))} "
                f"| {ratio(r.get('wake_p50_us'), base.get('p50_us'))} "
                f"| {ratio(r.get('wake_p99_us'), base.get('p99_us'))} | {fmt(r.get('steal_pct'))} "
                f"| {fmt(r.get('page_faults_minor'))}+{fmt(r.get('page_faults_major'))} / {fmt(r.get('alloc_calls'))} "
                f"| {fmt(r.get('loadavg'))} |"
            )
        else:
            why = r.get("status", "not run")
            lines.append(f"| {name} | {why} | | | | | | | | | |")
    lines.append("")
    lines.append("| cyclictest baseline | samples | p50 / p99 / p99.9 / max (us) | overflows | steal % | load avg before |")
    lines.append("|---|---|---|---|---|---|")
    for name, r in results.items():
        if name.startswith("cyclictest-"):
            pcts = " / ".join(fmt(r.get(k)) for k in ("p50_us", "p99_us", "p999_us", "max_us"))
            lines.append(
                f"| {name} | {r.get('samples')} | {pcts} | {r.get('overflows')} | {fmt(r.get('steal_pct'))} "
                f"| {fmt(r.get('loadavg'))} |"
            )
    return "\n".join(lines) + pairs_table(results)


def pairs_table(results):
    """Markdown: the alternated 1 kHz idle pairs (`-pN` suffixes), each rtmaster/cyclictest ratio at
    p50, p99, p99.9 and max, then the median and the min-max spread over the pairs."""
    rows = []
    for name, r in results.items():
        m = re.match(r"^rtmaster-(.+)-p(\d+)$", name)
        if not m or r.get("status") != "ok":
            continue
        base = results.get(r.get("baseline", ""), {})
        ratios = []
        for mine, theirs in (("wake_p50_us", "p50_us"), ("wake_p99_us", "p99_us"),
                             ("wake_p999_us", "p999_us"), ("wake_max_us", "max_us")):
            a, b = r.get(mine), base.get(theirs)
            ratios.append(a / b if isinstance(a, (int, float)) and isinstance(b, (int, float)) and b > 0 else None)
        rows.append((m.group(1), int(m.group(2)), ratios))
    if not rows:
        return ""
    lines = ["", "", "| alternated pair | rtmaster/cyclictest p50 | p99 | p99.9 | max |", "|---|---|---|---|---|"]
    for scen, i, ratios in sorted(rows):
        lines.append(f"| {scen} pair {i} | " + " | ".join("n/a" if x is None else f"{x:.2f}" for x in ratios) + " |")
    for scen in sorted({r[0] for r in rows}):
        cols = list(zip(*[r[2] for r in rows if r[0] == scen]))
        cells = []
        for col in cols:
            xs = sorted(x for x in col if x is not None)
            if not xs:
                cells.append("n/a")
                continue
            med = xs[len(xs) // 2] if len(xs) % 2 else (xs[len(xs) // 2 - 1] + xs[len(xs) // 2]) / 2
            cells.append(f"**{med:.2f}** ({xs[0]:.2f}–{xs[-1]:.2f})")
        lines.append(f"| {scen}: median (min–max) over {len(cols[0])} pairs | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def extras(pairs):
    out = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"summarize.py: expected KEY=VALUE, got {pair!r}")
        try:
            out[key] = json.loads(value)
        except ValueError:
            out[key] = value
    return out


def main(argv):
    if len(argv) < 3 or argv[1] not in ("hist", "inspect", "table"):
        sys.stderr.write(__doc__)
        return 2
    cmd, arg = argv[1], argv[2]
    if cmd == "hist":
        doc = parse_hist(pathlib.Path(arg).read_text())
        doc.update({"kind": "cyclictest", "status": "ok"})
        print(json.dumps({**doc, **extras(argv[3:])}, indent=1))
    elif cmd == "inspect":
        doc = normalise_inspect(json.loads(pathlib.Path(arg).read_text()))
        doc.update({"kind": "rtmaster", "status": "ok"})
        more = extras(argv[3:])
        if "launch_log" in more:
            doc.update(from_launch_log(pathlib.Path(str(more["launch_log"])).read_text(errors="replace")))
        print(json.dumps({**doc, **more}, indent=1))
    else:
        print(table(arg))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
