"""A finished rtmaster session folder is a rosbag2 bag, and msg/ is a ROS 2 interface package.

`rosbags` (a ROS-free implementation of rosbag2) opens the folder through its `metadata.yaml`
with `AnyReader`, as `ros2 bag info DIR` would; every message deserializes with the types built
from the definitions embedded in the files, the counts agree with the `mcap` library's reading of
each file, and the values equal `rtmaster inspect --csv`. No ROS 2 is installed here: the
package's files are checked by parsing them (package.xml as XML, CMakeLists.txt's interface list,
every .msg file with rosbags' ROS 2 message parser).

Run by `cargo test -p rtmaster-system-tests --test mcap_rosbag2`, which writes a rotated session
and sets RTMASTER_BAG, RTMASTER_CSV, RTMASTER_MSG_PKG, RTMASTER_JOINTS.
"""

import csv
import os
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_types_from_msg
from ruamel.yaml import YAML

BAG = Path(os.environ["RTMASTER_BAG"])
CSV = os.environ["RTMASTER_CSV"]
MSG_PKG = Path(os.environ["RTMASTER_MSG_PKG"])
JOINTS = os.environ["RTMASTER_JOINTS"].split(",")


def metadata():
    return YAML(typ="safe").load((BAG / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


@pytest.fixture(scope="module")
def bag():
    with AnyReader([BAG]) as reader:
        msgs = [
            (c.topic, c.msgtype, t, reader.deserialize(raw, c.msgtype))
            for c, t, raw in reader.messages()
        ]
        info = {
            "message_count": reader.message_count,
            "start_time": reader.start_time,
            "end_time": reader.end_time,
            "topics": {c.topic: (c.msgtype, c.msgcount) for c in reader.connections},
        }
    return msgs, info


def test_metadata_lists_every_file_of_the_session():
    m = metadata()
    files = sorted(p.name for p in BAG.glob("*.mcap"))
    assert len(files) >= 2, "the test session is rotated"
    assert sorted(m["relative_file_paths"]) == files
    assert [f["path"] for f in m["files"]] == m["relative_file_paths"]
    assert m["storage_identifier"] == "mcap"
    assert m["version"] == 5


def test_counts_agree_with_the_mcap_library_file_by_file():
    m = metadata()
    for entry in m["files"]:
        with open(BAG / entry["path"], "rb") as f:
            stats = make_reader(f).get_summary().statistics
        assert entry["message_count"] == stats.message_count, entry["path"]
        assert entry["starting_time"]["nanoseconds_since_epoch"] == stats.message_start_time
        assert entry["duration"]["nanoseconds"] == stats.message_end_time - stats.message_start_time
    assert m["message_count"] == sum(e["message_count"] for e in m["files"])


def test_any_reader_opens_the_folder_and_decodes_every_message(bag):
    msgs, info = bag
    m = metadata()
    assert info["message_count"] == m["message_count"] == len(msgs)
    for t in m["topics_with_message_count"]:
        name = t["topic_metadata"]["name"]
        assert info["topics"][name] == (t["topic_metadata"]["type"], t["message_count"]), name
        assert sum(1 for topic, *_ in msgs if topic == name) == t["message_count"], name
    stamps = [t for *_, t, _ in msgs]
    assert info["start_time"] == min(stamps)
    assert info["end_time"] == max(stamps) + 1


def test_values_equal_inspect_csv(bag):
    msgs, _ = bag
    with open(CSV, newline="") as f:
        rows = {int(r["cycle"]): r for r in csv.DictReader(f)}
    states = [msg for topic, _, _, msg in msgs if topic == "/rtmaster/controller_state"]
    assert len(states) == len(rows)
    for msg in states:
        row = rows[msg.cycle]
        for i in range(len(JOINTS)):
            assert msg.error_rad[i] == float(row[f"error_rad[{i}]"])
            assert msg.gain_kgm2[i] == float(row[f"gain_kgm2[{i}]"])


def test_diagnostics_hold_one_status_per_joint(bag):
    msgs, _ = bag
    diags = [msg for topic, _, _, msg in msgs if topic == "/diagnostics"]
    assert diags
    keys = {"al_state", "al_status_code", "cia402_state", "error_code", "consecutive_misses",
            "misses_total", "losses", "recoveries", "rejected_frames", "wkc_share_pct"}
    for d in diags:
        by_name = {s.name: s for s in d.status}
        assert "rtmaster: logger" in by_name
        for j in JOINTS:
            s = by_name[f"rtmaster/joint/{j}"]
            assert s.level in (0, 1, 2)
            assert keys <= {kv.key for kv in s.values}, j


def test_msg_is_a_ros2_interface_package():
    root = ET.parse(MSG_PKG / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "rtmaster_msgs"
    for tag in ["version", "description", "maintainer", "license"]:
        assert (root.findtext(tag) or "").strip(), tag
    assert root.find("maintainer").get("email")
    tools = {e.text for e in root.findall("buildtool_depend")}
    assert {"ament_cmake", "rosidl_default_generators"} <= tools
    assert "std_msgs" in {e.text for e in root.findall("depend")}
    assert "rosidl_default_runtime" in {e.text for e in root.findall("exec_depend")}
    assert root.findtext("member_of_group") == "rosidl_interface_packages"
    assert root.find("export").findtext("build_type") == "ament_cmake"

    cmake = (MSG_PKG / "CMakeLists.txt").read_text()
    assert re.search(r"project\(rtmaster_msgs\)", cmake)
    listed = re.search(r"rosidl_generate_interfaces\(\$\{PROJECT_NAME\}(.*?)\)", cmake, re.S).group(1)
    listed = re.findall(r'"(msg/[A-Za-z0-9]+\.msg)"', listed)
    files = sorted(str(p.relative_to(MSG_PKG)) for p in (MSG_PKG / "msg").glob("*.msg"))
    assert sorted(listed) == files and files
    for f in files:
        name = Path(f).stem
        assert re.fullmatch(r"[A-Z][A-Za-z0-9]*", name), "ROS 2 type names are CamelCase"
        types = get_types_from_msg((MSG_PKG / f).read_text(), f"rtmaster_msgs/msg/{name}")
        consts, fields = types[f"rtmaster_msgs/msg/{name}"]
        assert fields
        for field, _ in fields:
            assert re.fullmatch(r"[a-z][a-z0-9_]*", field), f"{f}: field {field}"


def test_the_bag_carries_the_packages_definitions():
    with AnyReader([BAG]) as reader:
        for c in reader.connections:
            if c.msgtype.startswith("rtmaster_msgs/msg/"):
                name = c.msgtype.rsplit("/", 1)[1]
                text = (MSG_PKG / "msg" / f"{name}.msg").read_text()
                assert c.msgdef.data.startswith(text), c.msgtype
