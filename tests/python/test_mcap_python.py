"""Independent check of rtmaster's MCAP logs with the reference Python readers.

`mcap` + `mcap-ros2-support` decode every message from the schema text alone (no rtmaster code),
so a CDR layout that disagrees with the ros2msg schema fails here. Values are compared with
`rtmaster inspect --csv`, i.e. rtmaster's own decoder.

Run by `cargo test -p rtmaster-system-tests --test mcap_python`, which writes a fresh log and the
CSV files and sets RTMASTER_MCAP, RTMASTER_CSV_DIR, RTMASTER_CYCLES, RTMASTER_MISS_FLOOD.
"""

import csv
import os
import re

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

MCAP = os.environ["RTMASTER_MCAP"]
CSV_DIR = os.environ["RTMASTER_CSV_DIR"]
CYCLES = int(os.environ["RTMASTER_CYCLES"])
MISS_FLOOD = int(os.environ.get("RTMASTER_MISS_FLOOD", "0"))

PER_CYCLE = ["/joint_states", "/rtmaster/controller_state", "/rtmaster/cycle_timing"]


def csv_name(topic):
    return topic.strip("/").replace("/", "_") + ".csv"


@pytest.fixture(scope="module")
def messages():
    with open(MCAP, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out = [(ch.topic, m, msg) for _, ch, m, msg in reader.iter_decoded_messages()]
        stats = reader.get_summary().statistics
    return out, stats


def by_topic(messages, topic):
    return [(m, msg) for t, m, msg in messages[0] if t == topic]


def stamp_ns(msg):
    s = msg.header.stamp if hasattr(msg, "header") else msg.stamp
    return s.sec * 1_000_000_000 + s.nanosec


def test_every_message_decodes(messages):
    decoded, stats = messages
    assert len(decoded) == stats.message_count
    topics = {t for t, _, _ in decoded}
    assert {"/joint_states", "/rtmaster/controller_state", "/rtmaster/cycle_timing",
            "/diagnostics", "/rosout"} <= topics


@pytest.mark.parametrize("topic", PER_CYCLE)
def test_one_message_per_cycle_with_increasing_stamps(messages, topic):
    rows = by_topic(messages, topic)
    assert len(rows) == CYCLES
    assert [m.sequence for m, _ in rows] == list(range(CYCLES))
    if topic != "/joint_states":
        assert [msg.cycle for _, msg in rows] == list(range(CYCLES))
    stamps = [stamp_ns(msg) for _, msg in rows]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))
    assert all(m.log_time == s == m.publish_time for (m, _), s in zip(rows, stamps))


def value_of(msg, column):
    """The decoded value a CSV column names: `stamp_ns`, `field`, `field[i]`."""
    if column == "stamp_ns":
        return stamp_ns(msg)
    m = re.fullmatch(r"(\w+)\[(\d+)\]", column)
    if m:
        return getattr(msg, m.group(1))[int(m.group(2))]
    return getattr(msg, column)


def same(cell, value):
    if isinstance(value, float):
        return float(cell) == value
    if isinstance(value, int):
        return int(cell) == value
    return cell == value


@pytest.mark.parametrize("topic", PER_CYCLE + ["/rosout"])
def test_values_equal_inspect_csv(messages, topic):
    rows = by_topic(messages, topic)
    with open(os.path.join(CSV_DIR, csv_name(topic)), newline="") as f:
        table = list(csv.DictReader(f))
    assert len(table) == len(rows)
    assert len(table[0]) > 3
    for (_, msg), row in zip(rows, table):
        for column, cell in row.items():
            value = value_of(msg, column)
            assert same(cell, value), f"{topic} {column}: csv {cell!r} != decoded {value!r}"


def test_joint_state_carries_names_and_positions_controller_state_the_rest(messages):
    """/joint_states: names and the measured angle (float64); velocity and effort are left empty
    (the message allows it): controller_state carries them once, as float32."""
    (_, js), (_, cs) = by_topic(messages, "/joint_states")[0], by_topic(messages, "/rtmaster/controller_state")[0]
    assert len(js.name) == 6 and js.name[0] == "r_hip_pitch"
    assert len(js.position) == 6 and all(isinstance(q, float) for q in js.position)
    assert list(js.velocity) == [] and list(js.effort) == []
    assert len(cs.qd_meas_rad_s) == len(cs.torque_actual_nm) == len(cs.position_counts) == 6
    assert not hasattr(cs, "q_meas_rad")


def test_float32_fields_hold_float32_values(messages):
    """Every controller_state float is a float32 (its value survives a round trip through one)."""
    import struct
    for _, cs in by_topic(messages, "/rtmaster/controller_state")[:50]:
        for v in list(cs.error_rad) + list(cs.gain_kgm2) + list(cs.torque_cmd_nm):
            assert struct.unpack("<f", struct.pack("<f", v))[0] == v


def test_rosout_summarises_the_deadline_miss_flood(messages):
    logs = [msg for _, msg in by_topic(messages, "/rosout")]
    misses = [l for l in logs if l.function == "DeadlineMissed"]
    suppressed = [l for l in logs if l.function == "Suppressed"]
    assert len(misses) == min(MISS_FLOOD, 10)
    if MISS_FLOOD > 10:
        assert len(suppressed) == 1
        assert suppressed[0].msg.startswith(f"{MISS_FLOOD - 10} ")


def test_diagnostics_once_per_second(messages):
    diags = [msg for _, msg in by_topic(messages, "/diagnostics")]
    assert len(diags) == (CYCLES + 999) // 1000
    keys = {kv.key for kv in diags[0].status[0].values}
    assert {"queue_high_water", "log_drops_total", "flush_max_ms", "bytes_written_total", "file"} <= keys


def test_metadata_and_config_attachment():
    with open(MCAP, "rb") as f:
        reader = make_reader(f)
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
        header = reader.get_header()
    assert header.profile == "ros2"
    assert meta["rtmaster"]["joints"].split(",")[0] == "r_hip_pitch"
    assert meta["rtmaster"]["period_ns"] == "1000000"
    for key in ["robot", "rate_hz", "controller", "scenario", "clock", "rt_settings", "version",
                "start_wall_ns", "start_mono_ns", "session"]:
        assert key in meta["rtmaster"]
    assert "rtmaster_end" in meta
    cfg = attachments["config.toml"]
    assert cfg.media_type == "application/toml"
    assert b"[log]" in cfg.data
