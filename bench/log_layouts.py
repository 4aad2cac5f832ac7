"""Bytes per cycle of candidate log layouts, by re-encoding a real log of format 1.

    python3 bench/log_layouts.py runs/<session>/<session>_0.mcap [LEVELS] [CYCLES_PER_CHUNK]
    (LEVELS e.g. -3,1,3; default -3; chunk default 250 = one 250-ms flush at 1 kHz)

Decodes the per-cycle messages of a format-1 log (rtmaster_msgs 0.1.0: every float float64,
/joint_states with velocity and effort) with the mcap readers, re-encodes them as little-endian
CDR under each layout, frames them as MCAP message records (31-B header) in chunks of
CYCLES_PER_CHUNK cycles compressed with zstd at each level, and adds the 16-B message index entry
per message and ~220 B per chunk. For the log docs/logging.md ("Benchmark") measured, the model
gives 446.7 B/cycle for format 1 where `launch` measured 448. Needs `mcap`, `mcap-ros2-support`,
`zstandard`, `numpy`. The figures of docs/logging.md came from this script.
"""
import struct, sys, time
import numpy as np
import zstandard
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

path = sys.argv[1]
t0 = time.time()
data = {"/joint_states": [], "/rtmaster/controller_state": [], "/rtmaster/cycle_timing": []}
with open(path, "rb") as f:
    r = make_reader(f, decoder_factories=[DecoderFactory()])
    for _, ch, m, msg in r.iter_decoded_messages(topics=list(data)):
        data[ch.topic].append((m, msg))
n = len(data["/rtmaster/cycle_timing"])
print(f"decoded {n} cycles in {time.time()-t0:.1f}s", file=sys.stderr)
J = len(data["/joint_states"][0][1].name)
names = list(data["/joint_states"][0][1].name)

cs = [msg for _, msg in data["/rtmaster/controller_state"]]
ct = [msg for _, msg in data["/rtmaster/cycle_timing"]]
js = [msg for _, msg in data["/joint_states"]]
seqs = [m.sequence for m, _ in data["/rtmaster/cycle_timing"]]
stamps = [m.log_time for m, _ in data["/rtmaster/cycle_timing"]]


class W:
    def __init__(self):
        self.b = bytearray(b"\x00\x01\x00\x00")

    def al(self, a):
        off = len(self.b) - 4
        self.b += b"\0" * ((a - off % a) % a)

    def p(self, fmt, v, a):
        self.al(a)
        self.b += struct.pack("<" + fmt, v)

    def u8(self, v): self.b += struct.pack("<B", v)
    def u16(self, v): self.p("H", v, 2)
    def u32(self, v): self.p("I", v, 4)
    def i32(self, v): self.p("i", v, 4)
    def u64(self, v): self.p("Q", v, 8)
    def f64(self, v): self.p("d", v, 8)
    def f32(self, v): self.p("f", v, 4)

    def s(self, t):
        self.u32(len(t) + 1)
        self.b += t.encode() + b"\0"

    def seq(self, kind, vals):
        self.u32(len(vals))
        for v in vals:
            getattr(self, kind)(v)

    def time(self, ns):
        self.i32(ns // 10**9)
        self.u32(ns % 10**9)


def header(w, ns):
    w.time(ns)
    w.s("")


RES = 1e-5


def enc_js(k, variant):
    m = js[k]
    w = W()
    header(w, stamps[k])
    w.u32(J)
    for x in m.name:
        w.s(x)
    w.seq("f64", [float(np.float32(q)) for q in m.position] if variant.get("js_pos32") else m.position)
    if variant.get("js_vel", True):
        w.seq("f64", m.velocity)
    else:
        w.u32(0)
    if variant.get("js_eff", True):
        w.seq("f64", m.effort)
    else:
        w.u32(0)
    return bytes(w.b)


CS_FIELDS = ["q_des_rad", "qd_des_rad_s", "qdd_des_rad_s2", "q_meas_rad", "qd_meas_rad_s",
             "qdd_meas_rad_s2", "error_rad", "error_rate_rad_s", "torque_cmd_nm",
             "torque_actual_nm", "sliding", "gain_kgm2", "tde_nm"]


def enc_cs(k, variant):
    m = cs[k]
    w = W()
    header(w, stamps[k])
    w.u64(m.cycle)
    if variant.get("time_s", "f64") == "f64":
        w.f64(m.time_s)
    w.s(m.controller)
    types = variant.get("cs", {})
    for f in CS_FIELDS:
        t = types.get(f, "f64")
        if t == "drop":
            continue
        vals = list(getattr(m, f))
        if t == "inc":
            w.seq("i32", [int(round(v / RES)) for v in vals])
        else:
            w.seq(t, vals)
    w.seq("i32", m.position_counts)
    w.seq("u16", m.statusword)
    w.seq("u16", m.al_status_code)
    w.u32(J); [w.u8(x) for x in m.al_state]
    w.u32(J); [w.u8(x) for x in m.reply_ok]
    w.seq("u16", m.consecutive_misses)
    return bytes(w.b)


def enc_ct(k, variant):
    m = ct[k]
    w = W()
    header(w, stamps[k])
    w.u64(m.cycle)
    if variant.get("time_s", "f64") == "f64":
        w.f64(m.time_s)
    t = variant.get("ct", "f64")
    for v in (m.wake_latency_us, m.compute_us, m.round_trip_us):
        if t == "ns":
            w.i32(int(round(v * 1000)))
        else:
            getattr(w, t)(v)
    w.u16(m.wkc_answered)
    w.u16(m.wkc_expected)
    w.u8(m.wkc_verdict)
    w.u32(m.missed_deadlines_total)
    w.u32(m.log_drops_total)
    return bytes(w.b)


def record(ch, k, payload):
    return struct.pack("<BQHIQQ", 5, 2 + 4 + 8 + 8 + len(payload), ch, seqs[k] & 0xFFFFFFFF,
                       stamps[k], stamps[k]) + payload


def measure(variant, level=-3, cycles_per_chunk=250):
    raw = [0, 0, 0]
    msgs = []
    for k in range(n):
        a, b, c = enc_js(k, variant), enc_cs(k, variant), enc_ct(k, variant)
        raw[0] += len(a); raw[1] += len(b); raw[2] += len(c)
        msgs.append(record(1, k, a) + record(2, k, b) + record(3, k, c))
    comp = zstandard.ZstdCompressor(level=level)
    total = 0
    chunks = 0
    for i in range(0, n, cycles_per_chunk):
        blob = b"".join(msgs[i:i + cycles_per_chunk])
        total += len(comp.compress(blob))
        chunks += 1
    index = 16 * 3 * n
    per_chunk = 220 * chunks
    return (total + index + per_chunk) / n, total / n, [x / n for x in raw]


T1 = ("error_rad", "error_rate_rad_s", "gain_kgm2")


def layout(js_pos_only=True, f32=(), drop=(), ct="f32", js_pos32=False):
    cs = {f: ("drop" if f in drop else "f32") for f in CS_FIELDS if f in drop or f in f32}
    return {"js_vel": not js_pos_only, "js_eff": not js_pos_only, "cs": cs, "ct": ct,
            "js_pos32": js_pos32}


NON_T1 = [f for f in CS_FIELDS if f not in T1]
LAYOUTS = {
    "format 1 (all float64)": {},
    "float32 but e, ė, M̄": layout(js_pos_only=False, f32=NON_T1),
    "+ /joint_states position only": layout(f32=NON_T1),
    "+ no q_meas_rad (e, ė, M̄ float64)": layout(f32=NON_T1, drop=("q_meas_rad",)),
    "+ e, ė, M̄ float32": layout(f32=CS_FIELDS, drop=("q_meas_rad",)),
    "format 2 (+ position to float32)": layout(f32=CS_FIELDS, drop=("q_meas_rad",), js_pos32=True),
}

if __name__ == "__main__":
    levels = [int(x) for x in sys.argv[2].split(",")] if len(sys.argv) > 2 else [-3]
    cpc = int(sys.argv[3]) if len(sys.argv) > 3 else 250
    for lv in levels:
        for name, var in LAYOUTS.items():
            tot, chunk, raw = measure(var, lv, cpc)
            print(f"zstd {lv:3d}, {cpc} cycles/chunk: {tot:6.1f} B/cycle  {name}"
                  f"  (raw js/cs/ct {raw[0]:.0f}/{raw[1]:.0f}/{raw[2]:.0f} B)", flush=True)
