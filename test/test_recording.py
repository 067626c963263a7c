"""rosbag2/MCAP recording: our bags read by an independent reader (rosbags), rosbags' bags read
by ours, files cut at many offsets or by a killed writer, and bad input named."""

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
import tracemalloc
from array import array
from pathlib import Path

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from rosbags.interfaces import QosReliability
from rosbags.rosbag2 import Reader as RosbagsReader
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore

from flexgripper import msgs as m
from flexgripper.errors import InputError
from flexgripper.recording import BagReader, BagWriter, summarize

JAZZY = get_typestore(Stores.ROS2_JAZZY)
REPO = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000          # log time of the first message [ns]
JS, FC, DG, MK = ("/gripper/joint_states", "/gripper/force_command", "/gripper/diagnostics",
                  "/gripper/markers")
RUN = {"mechanism_yaml": "bodies: [base, jaw]\n", "parameters_json": json.dumps({"rate": 1000})}


def joint_state(i):
    msg = m.JointState(name=["h1_x", "h1_y", "h1_theta"],
                       position=[i * 1e-6, -i * 2e-6, 0.5], velocity=[0.0, 1.0, float(i)],
                       effort=[0.25, 0.5, 0.75])
    msg.header.frame_id = "gripper_base"
    m.time_from_ns(T0 + i * 1_000_000, msg.header.stamp)
    return msg


def write_bag(path, n=400, chunk_size=1024 * 1024, **kwargs):
    """n joint states at 1 kHz, a force command every 10th, one diagnostic and one marker.
    Returns the list of (topic, log_time, publish_time, msg) written, in order."""
    written = []
    with BagWriter(path, metadata=RUN, custom_data={"operator": "test"},
                   chunk_size=chunk_size, **kwargs) as bag:
        bag.add_topic(JS, m.JointState, "sensor_data")
        bag.add_topic(FC, m.Float64MultiArray, "reliable")
        bag.add_topic(DG, "diagnostic_msgs/msg/DiagnosticArray")
        bag.add_topic(MK, m.MarkerArray, {"durability": "transient_local", "depth": 1})
        marker = m.Marker(type=m.Marker.LINE_STRIP, points=[m.Point(x=1e-3), m.Point(y=2e-3)],
                          colors=[m.ColorRGBA(r=1.0, a=1.0)], text="jaw")
        marker.scale.x = 1e-4
        written.append((MK, T0, T0, m.MarkerArray(markers=[marker])))
        for i in range(n):
            t = T0 + i * 1_000_000
            written.append((JS, t, t - 1000, joint_state(i)))
            if i % 10 == 0:
                written.append((FC, t + 1, t + 1, m.Float64MultiArray(data=[0.01 * i, -0.5])))
        status = m.DiagnosticStatus(level=m.DiagnosticStatus.WARN, name="stress",
                                    values=[m.KeyValue(key="ratio", value="0.8")])
        written.append((DG, T0 + n * 1_000_000, T0 + n * 1_000_000,
                        m.DiagnosticArray(status=[status])))
        for topic, t, p, msg in written:
            bag.write(topic, msg, t, p)
    return written


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("bags") / "run1"
    return path, write_bag(path, chunk_size=4096)


# --------------------------------------------------------------------------------------------
# our bag, read by rosbags (independent) and by mcap


def test_rosbags_reads_our_bag(bag):
    path, written = bag
    with RosbagsReader(path) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            JS: "sensor_msgs/msg/JointState", FC: "std_msgs/msg/Float64MultiArray",
            DG: "diagnostic_msgs/msg/DiagnosticArray", MK: "visualization_msgs/msg/MarkerArray"}
        assert {t: c.msgcount for t, c in conns.items()} == {JS: 400, FC: 40, DG: 1, MK: 1}
        for topic, c in conns.items():
            assert c.digest == m.type_hash(m.MESSAGE_TYPES[c.msgtype])
            assert c.ext.serialization_format == "cdr"
        assert conns[JS].ext.offered_qos_profiles[0].reliability == QosReliability.BEST_EFFORT
        assert conns[JS].ext.offered_qos_profiles[0].depth == 5
        assert conns[FC].ext.offered_qos_profiles[0].reliability == QosReliability.RELIABLE
        assert conns[MK].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        assert reader.ros_distro == "jazzy"
        assert reader.message_count == len(written)
        got = {}
        for c, t, raw in reader.messages():
            got.setdefault(c.topic, []).append((t, JAZZY.deserialize_cdr(raw, c.msgtype)))
    js = got[JS]
    assert [t for t, _ in js] == [T0 + i * 1_000_000 for i in range(400)]
    last = js[-1][1]
    assert list(last.name) == ["h1_x", "h1_y", "h1_theta"]
    assert list(last.position) == list(joint_state(399).position)
    assert (last.header.stamp.sec, last.header.stamp.nanosec) == (1_700_000_000, 399_000_000)
    assert last.header.frame_id == "gripper_base"
    assert list(got[FC][3][1].data) == [0.3, -0.5]
    status = got[DG][0][1].status[0]
    assert (status.level, status.name, status.values[0].value) == (1, "stress", "0.8")
    marker = got[MK][0][1].markers[0]
    assert (marker.type, marker.text, marker.points[1].y) == (4, "jaw", 2e-3)
    assert marker.pose.orientation.w == 1.0


def test_file_layout_is_rosbag2s(bag):
    """What rosbag2 Jazzy's MCAP plugin writes: profile, schemas, channel metadata keys and
    QoS YAML, log and publish times, zstd chunks with indexes, rosbag2 metadata records."""
    path, written = bag
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run1_0.mcap"]
    with open(path / "run1_0.mcap", "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        for schema in summary.schemas.values():
            assert schema.encoding == "ros2msg"
            assert schema.data.decode() == m.MESSAGE_TYPES[schema.name].FULL_TEXT
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            qos = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert list(qos[0]) == ["history", "depth", "reliability", "durability", "deadline",
                                    "lifespan", "liveliness", "liveliness_lease_duration",
                                    "avoid_ros_namespace_conventions"]
            assert qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
            assert not channel.metadata["offered_qos_profiles"].endswith("\n")
        assert len(summary.chunk_indexes) > 5
        assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
        assert all(ci.message_index_length > 0 for ci in summary.chunk_indexes)
        assert summary.statistics.message_count == len(written)
        times = [(msg.log_time, msg.publish_time) for _, _, msg in reader.iter_messages()]
        assert times == [(t, p) for _, t, p, _ in written]
        records = list(reader.iter_metadata())
    assert [r.name for r in records] == ["flexgripper", "rosbag2", "rosbag2"]
    import hashlib

    run = {**RUN, "flexgripper_version": "0.1.0"}       # sealed by its own SHA-256
    seal = hashlib.sha256(json.dumps(run, sort_keys=True).encode()).hexdigest()
    assert records[0].metadata == {**run, "sha256": seal}
    final = yaml.safe_load(records[2].metadata["serialized_metadata"])
    assert final["version"] == 9 and final["message_count"] == len(written)
    assert yaml.safe_load(records[1].metadata["serialized_metadata"])["message_count"] == 0

    doc = yaml.safe_load((path / "metadata.yaml").read_text())
    info = doc["rosbag2_bagfile_information"]
    assert list(info) == ["version", "storage_identifier", "duration", "starting_time",
                          "message_count", "topics_with_message_count", "compression_format",
                          "compression_mode", "relative_file_paths", "files", "custom_data",
                          "ros_distro"]
    assert (info["version"], info["storage_identifier"], info["ros_distro"]) == \
        (9, "mcap", "jazzy")
    assert info["relative_file_paths"] == ["run1_0.mcap"]
    assert info["starting_time"] == {"nanoseconds_since_epoch": T0}
    assert info["duration"] == {"nanoseconds": 400 * 1_000_000}
    assert info["custom_data"] == {"operator": "test"}
    topic = info["topics_with_message_count"][0]
    assert list(topic["topic_metadata"]) == ["name", "type", "serialization_format",
                                             "offered_qos_profiles", "type_description_hash"]
    assert topic["topic_metadata"]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    assert topic["topic_metadata"]["type_description_hash"] == m.type_hash(m.JointState)
    assert "&id" not in (path / "metadata.yaml").read_text()       # no YAML anchors


@pytest.mark.parametrize("compression", ["lz4", "none"])
def test_other_compressions(tmp_path, compression):
    path = tmp_path / "b"
    write_bag(path, n=50, chunk_size=2048, compression=compression)
    with open(path / "b_0.mcap", "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert {ci.compression for ci in chunks} == {"lz4" if compression == "lz4" else ""}
    with RosbagsReader(path) as reader:
        assert reader.message_count == 50 + 5 + 2


def test_empty_bag_is_valid(tmp_path):
    path = tmp_path / "empty"
    with BagWriter(path) as bag:
        bag.add_topic(FC, m.Float64MultiArray)
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 0
    assert info["starting_time"]["nanoseconds_since_epoch"] == 2**63 - 1   # as rosbag2 does
    with RosbagsReader(path) as reader:
        assert [c.topic for c in reader.connections] == [FC]
    s = summarize(path)
    assert s.message_count == 0 and s.topics[FC].count == 0 and s.duration_s == 0.0
    assert not s.truncated


# --------------------------------------------------------------------------------------------
# our reader on our bag


def test_reader_yields_our_dataclasses(bag):
    path, written = bag
    reader = BagReader(path)
    got = list(reader.messages())
    assert [(g.topic, g.log_time_ns, g.publish_time_ns) for g in got] == \
        [(t, lt, pt) for t, lt, pt, _ in written]
    assert [g.msg for g in got] == [msg for *_, msg in written]
    assert got[1].type == "sensor_msgs/msg/JointState" and type(got[1].msg) is m.JointState
    assert not reader.truncated and reader.problem is None and reader.problems == []
    assert BagReader(path / "run1_0.mcap").run_metadata()["mechanism_yaml"] == \
        RUN["mechanism_yaml"]


def test_reader_filters_and_raw_bytes(bag):
    path, written = bag
    reader = BagReader(path)
    fc = list(reader.messages(FC))
    assert len(fc) == 40 and {g.topic for g in fc} == {FC}
    window = list(reader.messages([JS], start_ns=T0 + 100_000_000, end_ns=T0 + 200_000_000))
    assert [g.msg for g in window] == [joint_state(i) for i in range(100, 200)]
    raw = next(reader.messages(DG, decode=False))
    assert raw.msg == m.to_cdr(written[-1][3])


def test_summary(bag):
    path, written = bag
    s = summarize(path)
    assert s.message_count == len(written) and not s.truncated
    assert s.topics[JS].count == 400 and s.topics[JS].rate_hz == pytest.approx(1000.0)
    assert s.topics[FC].rate_hz == pytest.approx(100.0)
    assert s.topics[DG].rate_hz is None
    assert (s.start_ns, s.end_ns) == (T0, T0 + 400 * 1_000_000)
    assert s.duration_s == pytest.approx(0.4)
    assert s.topics[JS].type_hash == m.type_hash(m.JointState)
    assert s.topics[JS].offered_qos[0]["reliability"] == "best_effort"
    assert s.run_metadata["parameters_json"] == RUN["parameters_json"]
    assert s.ros_distro == "jazzy"
    # the index-based summary equals a full scan of the data
    reader = BagReader(path)
    reader._files[0].summary = None
    reader._files[0].chunk_channels = {}
    scanned = reader.summary()
    assert scanned.topics == s.topics and scanned.run_metadata == s.run_metadata
    assert "/gripper/joint_states" in s.describe()


def test_progress_and_streaming(bag):
    path, _ = bag
    calls = []
    reader = BagReader(path, progress=lambda done, total: calls.append((done, total)))
    total = (path / "run1_0.mcap").stat().st_size
    it = reader.messages()
    next(it)
    assert calls and calls[-1][0] < total / 4        # only the start of the file was read
    for _ in it:
        pass
    assert calls[-1] == (total, total)
    assert len(calls) > 5                            # reported chunk by chunk
    assert all(a[0] <= b[0] for a, b in zip(calls, calls[1:]))


def test_reading_is_streamed_in_bounded_memory(tmp_path):
    """An hour at 1 kHz is never loaded at once: here 8 MB of messages in 64 kB chunks are
    read with well under 1 MB of Python memory at any time."""
    path = tmp_path / "long"
    payload = m.to_cdr(m.JointState(name=["h"] * 10, position=[0.5] * 10,
                                    velocity=[1.5] * 10, effort=[2.5] * 10))
    n = 8_000_000 // len(payload)
    with BagWriter(path, chunk_size=64 * 1024) as bag:
        bag.add_topic(JS, m.JointState, "sensor_data")
        for i in range(n):
            bag.write_cdr(JS, payload, T0 + i * 1_000_000)
    tracemalloc.start()
    try:
        count = sum(1 for _ in BagReader(path).messages(decode=False))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert count == n
    assert peak < 1_000_000, peak


def test_flush_puts_everything_on_disk(tmp_path):
    path = tmp_path / "flushed"
    bag = BagWriter(path)
    bag.add_topic(FC, m.Float64MultiArray)
    for i in range(3):
        bag.write(FC, m.Float64MultiArray(data=[float(i)]), T0 + i)
    assert bag.committed_message_count == 0              # still in the open 1 MB chunk
    bag.flush()
    assert bag.committed_message_count == 3
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == 3
    reader = BagReader(path)                             # the file as a crash would leave it
    assert [g.msg.data[0] for g in reader.messages()] == [0.0, 1.0, 2.0]
    assert reader.truncated
    bag.close()
    assert not BagReader(path).truncated and summarize(path).message_count == 3
    with pytest.raises(InputError, match="the bag is closed"):
        bag.write(FC, m.Float64MultiArray(), T0)


def test_a_chunk_the_disk_refuses_is_raised_and_close_frees_the_folder(tmp_path):
    """A chunk that cannot be written (a full disk) raises from the write that ended it,
    and every call after (no summary leaves it out); metadata.yaml does not count it, the
    chunks before stay readable, and closing frees the folder for the next writer."""
    path = tmp_path / "full"
    bag = BagWriter(path, chunk_size=1024)
    bag.add_topic(FC, m.Float64MultiArray)
    i = 0
    while bag.committed_message_count == 0:              # the first chunk lands
        bag.write(FC, m.Float64MultiArray(data=[float(i)] * 8), T0 + i)
        i += 1
    landed, good = bag.committed_message_count, bag._mcap._compress

    def full(data):
        raise OSError(28, "No space left on device")
    bag._mcap._compress = full
    with pytest.raises(OSError, match="No space left"):
        for k in range(i, i + 200):
            bag.write(FC, m.Float64MultiArray(data=[float(k)] * 8), T0 + k)
    assert bag.committed_message_count == landed          # metadata.yaml claims no more
    info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == landed
    bag._mcap._compress = good
    with pytest.raises(OSError, match="No space left"):     # never silent after it
        bag.write(FC, m.Float64MultiArray(data=[0.0] * 8), T0 + 10**6)
    with pytest.raises(OSError, match="No space left"):
        bag.close()
    assert not (tmp_path / ".full.lock").exists()
    reader = BagReader(path)
    assert [g.msg.data[0] for g in reader.messages()] == [float(k) for k in range(landed)]
    assert reader.truncated
    BagWriter(path, overwrite=True).close()              # the folder is free


def test_split_bag_folder_is_read_in_order(tmp_path):
    """rosbag2 splits long recordings into NAME_0.mcap, NAME_1.mcap...: read in index order."""
    parts = []
    for k in range(2):
        part = tmp_path / f"part{k}"
        with BagWriter(part) as bag:
            bag.add_topic(FC, m.Float64MultiArray)
            for i in range(5):
                bag.write(FC, m.Float64MultiArray(data=[10.0 * k + i]), T0 + 10 * k + i)
        parts.append(part / f"part{k}_0.mcap")
    split = tmp_path / "split"
    split.mkdir()
    shutil.copy(parts[1], split / "split_1.mcap")
    shutil.copy(parts[0], split / "split_0.mcap")
    reader = BagReader(split)
    assert [g.msg.data[0] for g in reader.messages()] == [0, 1, 2, 3, 4, 10, 11, 12, 13, 14]
    s = reader.summary()
    assert s.topics[FC].count == 10 and (s.start_ns, s.end_ns) == (T0, T0 + 14)


# --------------------------------------------------------------------------------------------
# cut files


def chunk_map(mcap_path):
    """(end of chunk record, messages in it) for each chunk, from mcap's own parser."""
    data = mcap_path.read_bytes()
    with open(mcap_path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    out = []
    for ci in summary.chunk_indexes:
        body = data[ci.chunk_start_offset + 9:ci.chunk_start_offset + ci.chunk_length]
        records = breakup_chunk(Chunk.read(ReadDataStream(io.BytesIO(body))))
        out.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length,
                    sum(isinstance(r, Message) for r in records)))
    return out


def test_cut_files_read_up_to_the_last_complete_chunk(bag, tmp_path):
    path, written = bag
    source = path / "run1_0.mcap"
    data = source.read_bytes()
    chunks = chunk_map(source)
    first_start = chunks[0][0]
    data_end = data.rfind(b"\x0f\x04\x00\x00\x00\x00\x00\x00\x00")      # DataEnd record
    cuts = {first_start - 3, first_start + 5, chunks[0][1], chunks[2][0] + 100,
            chunks[3][1], chunks[3][1] + 7, (chunks[5][0] + chunks[5][1]) // 2,
            chunks[-1][1] + 3, data_end, data_end + 20, len(data) - 1}
    for cut in sorted(cuts):
        bag_dir = tmp_path / f"cut{cut}"
        bag_dir.mkdir()
        shutil.copy(path / "metadata.yaml", bag_dir / "metadata.yaml")
        (bag_dir / "run1_0.mcap").write_bytes(data[:cut])
        expected = sum(n for _, end, n in chunks if end <= cut)
        reader = BagReader(bag_dir)
        assert reader.truncated, cut
        got = list(reader.messages())
        assert [(g.topic, g.msg) for g in got] == [(t, msg) for t, _, _, msg in
                                                   written[:expected]], cut
        assert reader.truncated and "run1_0.mcap" in reader.problem, cut
        if cut <= data_end:
            assert "truncated" in reader.problem and f"after {cut} bytes" in reader.problem
        else:
            assert expected == len(written) and "summary" in reader.problem
        s = reader.summary()
        assert s.truncated and s.message_count == expected, cut
        if cut > first_start:
            assert s.run_metadata["mechanism_yaml"] == RUN["mechanism_yaml"]


def test_corrupt_chunk_is_skipped_and_named(bag, tmp_path):
    path, written = bag
    data = bytearray((path / "run1_0.mcap").read_bytes())
    chunks = chunk_map(path / "run1_0.mcap")
    start, end, n = chunks[2]
    data[(start + end) // 2] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    reader = BagReader(bad)
    got = list(reader.messages())
    assert len(got) == len(written) - n
    assert any("corrupt" in p and f"byte {start}" in p for p in reader.problems)
    assert not reader.truncated


WRITER_SCRIPT = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, sys.argv[1])
    from flexgripper import msgs as m
    from flexgripper.recording import BagWriter
    bag = BagWriter(sys.argv[2], metadata={"run": "killed"}, chunk_size=4096)
    bag.add_topic("/gripper/joint_states", m.JointState, "sensor_data")
    committed, i, t_end = -1, 0, time.monotonic() + 30
    while time.monotonic() < t_end:           # never outlives a broken test for long
        msg = m.JointState(name=["a"], position=[float(i)])
        bag.write("/gripper/joint_states", msg, 1_000_000_000 + i * 1_000_000)
        i += 1
        if bag.committed_message_count != committed:
            committed = bag.committed_message_count
            print(committed, flush=True)
        if i % 50 == 0:
            time.sleep(0.001)
""")


def test_killed_writer_leaves_a_readable_bag(tmp_path):
    bag_dir = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(REPO), str(bag_dir)],
                            stdout=subprocess.PIPE, text=True)
    try:
        committed, deadline = 0, time.monotonic() + 20
        while committed < 500 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            committed = int(line)
        assert committed >= 500, "the writer did not get going"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL

    info = yaml.safe_load((bag_dir / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["relative_file_paths"] == ["killed_0.mcap"]
    reader = BagReader(bag_dir)
    got = list(reader.messages())
    assert reader.truncated and "killed_0.mcap is truncated" in reader.problem
    assert len(got) >= committed                 # nothing the writer reported on disk is lost
    assert info["message_count"] <= len(got)     # metadata.yaml never claims what is not there
    assert info["topics_with_message_count"][0]["message_count"] == info["message_count"]
    assert [g.msg.position[0] for g in got] == [float(i) for i in range(len(got))]
    assert reader.run_metadata()["run"] == "killed"


# --------------------------------------------------------------------------------------------
# a bag made by another tool: rosbags' rosbag2 writer, MCAP storage, version 9


def test_reads_a_bag_written_by_rosbags(tmp_path):
    path = tmp_path / "foreign"
    String = JAZZY.types["std_msgs/msg/String"]
    Log = JAZZY.types["rcl_interfaces/msg/Log"]
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        js = writer.add_connection(JS, "sensor_msgs/msg/JointState", typestore=JAZZY)
        chatter = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=JAZZY)
        rosout = writer.add_connection("/rosout", "rcl_interfaces/msg/Log", typestore=JAZZY)
        for i in range(20):
            d = m.to_dict(joint_state(i))
            t = T0 + i * 1_000_000
            ours = m.to_cdr(joint_state(i))
            theirs = JAZZY.serialize_cdr(JAZZY.deserialize_cdr(ours, js.msgtype), js.msgtype)
            assert d["name"] == ["h1_x", "h1_y", "h1_theta"]
            writer.write(js, t, bytes(theirs))
            writer.write(chatter, t + 5, bytes(JAZZY.serialize_cdr(String(data=f"hi {i}"),
                                                                    chatter.msgtype)))
        stamp = JAZZY.types["builtin_interfaces/msg/Time"](sec=1, nanosec=2)
        log = Log(stamp=stamp, level=20, name="n", msg="ok", file="f", function="g", line=3)
        writer.write(rosout, T0, bytes(JAZZY.serialize_cdr(log, rosout.msgtype)))

    for target in (path, next(path.glob("*.mcap"))):
        reader = BagReader(target)
        got = list(reader.messages())
        assert len(got) == 41 and not reader.truncated
        joints = [g.msg for g in got if g.topic == JS]
        assert joints == [joint_state(i) for i in range(20)]
        chat = [g for g in got if g.topic == "/chatter"]
        assert chat[3].type == "std_msgs/msg/String" and chat[3].msg.data == "hi 3"
        assert [g.msg.msg for g in got if g.topic == "/rosout"] == ["ok"]
        s = reader.summary()
        assert {t: v.count for t, v in s.topics.items()} == {JS: 20, "/chatter": 20,
                                                            "/rosout": 1}
        assert s.run_metadata is None and s.topics[JS].type == "sensor_msgs/msg/JointState"


def test_a_different_layout_is_not_forced_into_our_class(tmp_path):
    """A recorded type of the same name but another layout (e.g. an older distro's) is given
    as mcap-ros2-support's object, not silently mis-decoded into ours."""
    from mcap_ros2.writer import Writer as Ros2Writer
    path = tmp_path / "old.mcap"
    with open(path, "wb") as fh:
        writer = Ros2Writer(fh)
        schema = writer.register_msgdef("std_msgs/msg/Float64MultiArray", "float64[] data\n")
        writer.write_message("/x", schema, {"data": [1.0, 2.0]}, log_time=5, publish_time=5)
        writer.finish()
    got = list(BagReader(path).messages())
    assert got[0].msg.data == [1.0, 2.0] and not isinstance(got[0].msg, m.Float64MultiArray)


# --------------------------------------------------------------------------------------------
# bad input


def test_bad_files_are_named(tmp_path):
    with pytest.raises(InputError, match=r"nothere: does not exist"):
        BagReader(tmp_path / "nothere")
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    with pytest.raises(InputError, match=r"empty.mcap: is empty"):
        BagReader(empty)
    text = tmp_path / "notes.mcap"
    text.write_text("hello, this is not MCAP\n")
    with pytest.raises(InputError, match=r"notes.mcap: is not an MCAP file"):
        BagReader(text)
    folder = tmp_path / "folder"
    folder.mkdir()
    with pytest.raises(InputError, match=r"folder: holds no .mcap file"):
        BagReader(folder)
    (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "storage_identifier": "sqlite3", "relative_file_paths": ["folder_0.db3"]}}))
    with pytest.raises(InputError, match=r"metadata.yaml: storage_identifier is 'sqlite3'"):
        BagReader(folder)
    (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "storage_identifier": "mcap", "relative_file_paths": ["folder_0.mcap"]}}))
    with pytest.raises(InputError, match=r"lists folder_0.mcap, which is not in the folder"):
        BagReader(folder)
    (folder / "metadata.yaml").write_text(": : not yaml : [")
    with pytest.raises(InputError, match=r"metadata.yaml: is not a rosbag2 metadata file"):
        BagReader(folder)


def test_writer_refuses_bad_input(tmp_path):
    path = tmp_path / "b"
    write_bag(path, n=5)
    with pytest.raises(InputError, match=rf"{path}: folder exists and is not empty"):
        BagWriter(path)
    with BagWriter(path, overwrite=True) as bag:       # replaces the old bag
        bag.add_topic(FC, m.Float64MultiArray)
        with pytest.raises(InputError, match="topic '/gripper/force_command': was already"):
            bag.add_topic(FC, m.Float64MultiArray)
        with pytest.raises(InputError, match="topic 'points': must be a fully qualified"):
            bag.add_topic("points", m.Point)
        with pytest.raises(InputError, match="topic '/nope': unknown topic"):
            bag.write("/nope", m.Float64(), 1)
        with pytest.raises(InputError, match=r"expects std_msgs/msg/Float64MultiArray, got "
                                             r"Float64"):
            bag.write(FC, m.Float64(), 1)
        with pytest.raises(InputError, match="log_time_ns: must be in"):
            bag.write(FC, m.Float64MultiArray(), -1)
        with pytest.raises(InputError, match="publish_time_ns: must be an integer"):
            bag.write(FC, m.Float64MultiArray(), 1, 2.5)
        with pytest.raises(InputError, match=r"qos.reliability: must be one of"):
            bag.add_topic("/q", m.Float64, {"reliability": "sometimes"})
        with pytest.raises(InputError, match=r"qos.dpeth: unknown QoS key"):
            bag.add_topic("/q", m.Float64, {"dpeth": 3})
        with pytest.raises(InputError, match=r"unknown QoS preset 'fast'"):
            bag.add_topic("/q", m.Float64, "fast")
        with pytest.raises(InputError, match="is not a flexgripper.msgs class"):
            bag.add_topic("/q", dict)
    assert summarize(path).message_count == 0
    (path / "notes.txt").write_text("keep me")
    with pytest.raises(InputError, match="also holds notes.txt; not deleting"):
        BagWriter(path, overwrite=True)
    with pytest.raises(InputError) as err:
        BagWriter(tmp_path / "c", metadata={"rate": 1000}, compression="gzip", chunk_size=10)
    text = str(err.value)
    assert "metadata['rate']: must be a string" in text
    assert "compression: must be one of zstd, lz4, none" in text and "chunk_size" in text
    assert not (tmp_path / "c").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InputError, match="file: exists and is not a folder"):
        BagWriter(tmp_path / "file")


def test_one_writer_per_bag_folder(tmp_path):
    """A second writer of the same folder is refused while the first writes, even with
    overwrite (which would delete the first one's bag); afterwards the folder is free."""
    from flexgripper.recording import BagWriter

    first = BagWriter(tmp_path / "bag")
    first.add_topic("/gripper/setpoint", m.Float64)
    first.write("/gripper/setpoint", m.Float64(data=1.0), 10)
    with pytest.raises(InputError, match=r"a writer \(pid \d+\) is already writing"):
        BagWriter(tmp_path / "bag", overwrite=True)
    first.close()
    assert BagReader(tmp_path / "bag").summary().message_count == 1
    assert not (tmp_path / ".bag.lock").exists()
    second = BagWriter(tmp_path / "bag", overwrite=True)
    second.close()


def test_damaged_run_metadata_is_named_and_not_used(tmp_path):
    """The run metadata stands outside the chunks, where MCAP has no CRC: its own SHA-256
    finds a flipped byte in the mechanism text (the record is then not used, and the damage
    named), and a flipped length field costs no more memory than the file."""
    path = tmp_path / "bag"
    write_bag(path, n=50)
    mcap = next(path.glob("*.mcap"))
    intact = mcap.read_bytes()
    assert BagReader(path).run_metadata()["mechanism_yaml"] == RUN["mechanism_yaml"]
    assert "sha256" not in BagReader(path).run_metadata()
    text = intact.index(b"bodies: [base, jaw]")
    damaged = bytearray(intact)
    damaged[text + 9] ^= 0x20                            # 'base' -> 'Base'
    mcap.write_bytes(bytes(damaged))
    reader = BagReader(path)
    summary = reader.summary()
    assert summary.run_metadata is None and reader.metadata_damaged
    assert any("run metadata" in p and "damaged" in p for p in reader.problems)
    assert sum(1 for _ in reader.messages(JS)) == 50     # the messages are intact
    # the length of the mechanism string, its high byte: 4 GB claimed by a 0.1 MB file
    length_at = text - 4
    assert int.from_bytes(intact[length_at:text], "little") == len(RUN["mechanism_yaml"])
    damaged = bytearray(intact)
    damaged[length_at + 3] = 0xFF
    mcap.write_bytes(bytes(damaged))
    tracemalloc.start()
    reader = BagReader(path)
    reader.summary()
    n = sum(1 for _ in reader.messages(JS))
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert n == 50 and peak < 20 * len(intact) + 4e6, peak
    assert reader.run_metadata() is None
    assert any("record at byte" in p and "corrupt" in p for p in reader.problems)


def test_metadata_text_filled_in_equals_a_fresh_dump():
    """metadata.yaml is dumped once with its numbers left open and filled in at each chunk:
    the text must be what dumping the metadata gives, for any counts and times."""
    from flexgripper.recording.bag import qos_profiles
    from flexgripper.recording.metadata import (_MetadataText, _numbers, bag_metadata,
                                                dump_yaml)

    topics = [("/gripper/point_c", m.PoseStamped, qos_profiles("sensor_data")),
              ("/gripper/force_command", m.Float64MultiArray, qos_profiles("reliable"))]
    text = _MetadataText("b_0.mcap", topics, {"a": "1"})
    rng = np.random.default_rng(3)
    for start, end in [(None, None), (0, 0), (5, 2**62), (10**18, 10**18 + 12345)]:
        counts = {"/gripper/point_c": int(rng.integers(0, 10**9)),
                  "/gripper/force_command": int(rng.integers(0, 10**9))}
        want = dump_yaml({"rosbag2_bagfile_information": bag_metadata(
            "b_0.mcap", topics, counts, start, end, {"a": "1"})}) + "\n"
        assert text.fill(_numbers(topics, counts, start, end)) == want


def _random_messages(rng, n):
    """Messages of the fixed-shape topics with random values, in one shape per type."""
    names = [f"h{i}_{a}" for i in range(int(rng.integers(1, 8))) for a in "xy"]
    out = []
    for i in range(n):
        js = m.JointState(name=list(names), position=rng.normal(size=len(names)).tolist(),
                          velocity=rng.normal(size=len(names)).tolist(),
                          effort=(rng.normal(size=len(names)) * 1e300).tolist())
        js.header.frame_id = "gripper_base"
        m.time_from_ns(int(rng.integers(0, 2**31 * 10**9)), js.header.stamp)
        pc = m.PoseStamped()
        pc.header.frame_id = "gripper_base"
        pc.header.stamp.sec, pc.header.stamp.nanosec = int(rng.integers(0, 2**31)), \
            int(rng.integers(0, 2**32))
        pc.pose.position.x, pc.pose.orientation.w = float(rng.normal()), float("nan")
        fc = m.Float64MultiArray(data=rng.normal(size=2).tolist())
        fc.layout.data_offset = int(rng.integers(0, 2**32))
        out += [js, pc, fc, m.Float64(data=float(rng.normal()))]
    return out


def test_layout_encodes_what_the_library_encodes():
    """A batch laid out from a learnt layout is, message for message, the bytes of the
    rosbags serialiser, and so is each message packed alone (its values as numbers or as
    an array('d'), the integers' too); a message of another shape does not fit; a type with
    a field a layout cannot fill (DiagnosticStatus' byte level) has none."""
    from flexgripper.recording.layout import Layout

    rng = np.random.default_rng(7)
    batch = _random_messages(rng, 50)
    for kind in range(4):
        msgs_ = batch[kind::4]
        layout = Layout.learn(msgs_[0])
        assert layout is not None and all(layout.fits(x) for x in msgs_)
        rows = layout.encode([layout.values(x) for x in msgs_])
        pack = layout.packer()
        for x, row in zip(msgs_, rows):
            want = bytes(JAZZY.serialize_cdr(_library_copy(x), type(x).ROS_TYPE))
            assert row.tobytes() == want
            assert pack(layout.values(x)) == want            # one at a time, by struct
            assert pack(array("d", layout.values(x))) == want   # (the stamps as floats)
    js = batch[0]
    other = m.JointState(name=js.name[:-1], position=list(js.position)[:-1])
    assert not Layout.learn(js).fits(other)
    renamed = m.PoseStamped()
    renamed.header.frame_id = "world"
    assert not Layout.learn(batch[1]).fits(renamed)
    assert Layout.learn(m.DiagnosticArray(status=[m.DiagnosticStatus()])) is None


def _library_copy(msg):
    """The message as rosbags' own class (an independent path to the bytes)."""
    return JAZZY.deserialize_cdr(m.to_cdr(msg), type(msg).ROS_TYPE)


@pytest.mark.parametrize("shuffled", [False, True])
def test_batched_chunks_read_back_in_order_with_their_indexes(tmp_path, shuffled):
    """Fixed-shape messages (kept as values) and others (bytes) interleaved over many
    chunks, at a steady pace or in random order: mcap's reader and rosbags give every
    message back in the order written, with its times and bytes; each message index entry
    points at its message in the chunk."""
    from mcap.stream_reader import StreamReader
    from mcap.records import MessageIndex

    rng = np.random.default_rng(8)
    batch = _random_messages(rng, 300)
    if shuffled:
        batch = [batch[k] for k in rng.permutation(len(batch))]
    topics = {"sensor_msgs/msg/JointState": JS, "std_msgs/msg/Float64MultiArray": FC,
              "geometry_msgs/msg/PoseStamped": "/gripper/point_c",
              "std_msgs/msg/Float64": "/gripper/setpoint"}
    written = []
    with BagWriter(tmp_path / "b", chunk_size=8192) as bag:
        for t, topic in topics.items():
            bag.add_topic(topic, t)
        bag.add_topic(DG, "diagnostic_msgs/msg/DiagnosticArray")
        for i, x in enumerate(batch):
            topic, t = topics[type(x).ROS_TYPE], 1000 * i
            if i % 37 == 0:
                x = m.PoseStamped() if i % 2 else m.DiagnosticArray(
                    status=[m.DiagnosticStatus(name="n" * (i % 5))])
                topic = "/gripper/point_c" if i % 2 else DG
            bag.write(topic, x, t, t + 7)
            written.append((topic, t, t + 7, m.to_cdr(x)))
    mcap_file = tmp_path / "b" / "b_0.mcap"
    with open(mcap_file, "rb") as f:
        got = [(c.topic, g.log_time, g.publish_time, g.data)
               for _, c, g in make_reader(f).iter_messages(log_time_order=False)]
    assert got == written
    with RosbagsReader(tmp_path / "b") as reader:
        assert [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()] == \
            [(topic, t, data) for topic, t, _, data in written]
    chunks, indexed = [], 0
    with open(mcap_file, "rb") as f:
        for record in StreamReader(f, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Chunk):
                body = zstd_decompress(record.data)
                chunks.append(body)
            elif isinstance(record, MessageIndex):
                for log_time, offset in record.records:
                    msg = Message.read(ReadDataStream(io.BytesIO(chunks[-1][offset + 9:])), 0)
                    assert (msg.channel_id, msg.log_time) == (record.channel_id, log_time)
                    indexed += 1
    assert indexed == len(written) and len(chunks) > 10


def zstd_decompress(data: bytes) -> bytes:
    import zstandard
    return zstandard.ZstdDecompressor().decompress(data, max_output_size=1 << 26)


def test_a_topics_bound_writer_writes_the_bytes_of_write(tmp_path):
    """BagWriter.writer (what the recorder uses for a learnt topic) and BagWriter.write
    give the same file, byte for byte, whatever the messages' shapes and times."""
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    s = Standalone(params=sim_parameters(), controller=controller_parameters())
    s.setpoint_at(0.01, 2e-5)
    seen = []
    s.bus.listen(lambda topic, msg, now: seen.append((topic, msg, now)))
    s.run(0.3)
    seen = [x for x in seen if not isinstance(x[1], bytes)]        # markers: bytes as they are
    odd = m.JointState(name=["a"], position=[1.0])          # another shape, then back
    seen.insert(len(seen) // 2, ("/gripper/joint_states", odd, seen[len(seen) // 2][2]))
    files = []
    for bound in (False, True):
        with BagWriter(tmp_path / f"{bound}" / "b", chunk_size=16384) as bag:
            for name in dict.fromkeys(t for t, _, _ in seen):
                bag.add_topic(name, type(next(x for t, x, _ in seen if t == name)))
            writers = {}
            for topic, msg, now in seen:
                write = writers.get(topic)
                if not (bound and write is not None and write(msg, now, now + 1)):
                    bag.write(topic, msg, now, now + 1)
                    writers[topic] = bag.writer(topic)
        files.append((tmp_path / f"{bound}" / "b" / "b_0.mcap").read_bytes())
    assert files[0] == files[1]


def test_rows_scattered_into_a_chunk_land_where_one_by_one_copies_put_them():
    from flexgripper.recording.mcapstream import _scatter

    rng = np.random.default_rng(3)
    for n, width in [(1, 5), (2, 3), (40, 7), (300, 11)]:
        gaps = np.where(rng.random(n) < 0.1, rng.integers(1, 30, n), 4)   # a pace, broken
        dst = np.cumsum(width + gaps) - (width + gaps[0])
        block = rng.integers(0, 255, (n, width), dtype=np.uint8)
        want = np.zeros(int(dst[-1]) + width + 3, dtype=np.uint8)
        for i in range(n):
            want[dst[i]:dst[i] + width] = block[i]
        got = np.zeros_like(want)
        _scatter(got, dst, block)
        assert np.array_equal(got, want)


def test_rows_of_a_learnt_layout_are_the_messages_bytes(tmp_path):
    """A topic's messages given as their layout's values (the in-process run's path) are
    recorded as the messages themselves would be, in the same chunks and with the same
    metadata.yaml after every call: rows as arrays are added a call at a time, unless the
    chunk ends among them (also exactly at a call's last message: 8 calls a chunk); as
    tuples or a generator, one by one. A row of another length or of no numbers is
    refused, naming its topic, and so is a write to a closed bag."""
    def pose(x):
        p = m.PoseStamped()
        p.header.frame_id, p.header.stamp.sec, p.pose.position.x = "base", 3, x
        p.pose.orientation.w = 1.0
        return p

    n = 60
    for chunk in ("8 calls", 1024, 1400):
        out = []
        for rows in (False, "tuples", "arrays"):
            path = tmp_path / str(chunk) / str(rows) / "bag"
            w = BagWriter(path, compression="none", chunk_size=1024)
            w.add_topic("/a", m.PoseStamped)
            w.add_topic("/b", m.Float64)
            layout = w.learn("/a", pose(0.0))
            assert w.layout("/a") is layout and w.learn("/b", m.Float64()) is not None
            call = w._mcap.rows_size([layout, w.layout("/b")])
            w._mcap._chunk_size = 8 * call if chunk == "8 calls" else chunk
            fast, add_rows = [], w._mcap.add_rows
            w._mcap.add_rows = lambda *a: fast.append(1) or add_rows(*a)
            write, yamls = w.rows_writer(["/a", "/b"]), []
            for k in range(n):
                x = 1e-6 * (k + 1)
                if rows:
                    got = [layout.values(pose(x)), (2.0 * x,)]
                    write([array("d", r) for r in got] if rows == "arrays" else
                          [got[0], (v for v in got[1])], 10 + k, 10 + k)
                else:
                    f = m.Float64()
                    f.data = 2.0 * x
                    w.write("/a", pose(x), 10 + k)
                    w.write("/b", f, 10 + k)
                assert w.message_count == 2 * (k + 1)
                yamls.append((path / "metadata.yaml").read_text())
            assert len(fast) > (n // 2 if rows == "arrays" else -1) and \
                (rows == "arrays" or not fast)
            if rows:                     # refused whole, before anything is written
                for bad, where in ((1.0, 2.0), "'/b'"), (("x",), "'/b'"), (2.0, "'/b'"), \
                        (None, "2 topic"):
                    for kind in (tuple, lambda r: array("d", r)):
                        first = kind(layout.values(pose(0.0)))
                        last = [] if bad is None else [bad] if bad in (("x",), 2.0) else \
                            [kind(bad)]
                        with pytest.raises(InputError, match=where):
                            write([first] + last, 20 + n, 20 + n)
                assert w.message_count == 2 * n
            w.close()
            if rows:
                with pytest.raises(InputError, match="closed"):
                    write([layout.values(pose(0.0)), (1.0,)], 20, 20)
            with open(next(path.glob("*.mcap")), "rb") as f:
                reader = make_reader(f)
                chunks = [(c.message_start_time, c.message_end_time, c.uncompressed_size)
                          for c in reader.get_summary().chunk_indexes]
                out.append((yamls, chunks, [(c.topic, msg.log_time, msg.data)
                                            for _, c, msg in reader.iter_messages()]))
        assert len(out[0][1]) > 5                       # (chunks enough to tell)
        assert out[0] == out[1] == out[2] and len(out[0][2]) == 2 * n


@pytest.mark.parametrize("exact", [False, True])
def test_a_block_of_rows_is_the_messages_one_by_one_to_the_byte(tmp_path, exact):
    """block_writer: many messages of learnt layouts at once, in arrival order, with
    chunks ending inside blocks where one-by-one writes end them (``exact``: a message
    that fills its chunk to the byte): the same file to the byte, and the same
    metadata.yaml after every block. Bad blocks are refused whole."""
    from flexgripper.recording.layout import Layout
    from flexgripper.recording.mcapstream import McapStream

    rng = np.random.default_rng(7)
    topics = [JS, FC]

    def message(e, t):
        if e == 1:
            return m.Float64MultiArray(data=[float(rng.normal())])
        msg = m.JointState(name=["a", "b"], position=rng.normal(size=2).tolist(),
                           velocity=rng.normal(size=2).tolist())
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t, 10**9)
        return msg

    blocks, now = [], T0
    for size in (1, 3, 40, 250, 7, 400):                 # (the first one notes the start)
        kinds = np.ones(size, dtype=int) if exact else rng.integers(0, 2, size)
        log = now + np.cumsum(rng.integers(0, 3, size)) * 1_000_000
        now = int(log[-1])
        pairs = zip(kinds.tolist(), log.tolist())
        blocks.append((kinds, log, [message(e, t) for e, t in pairs]))
    layouts = [Layout.learn(blocks[0][2][0] if blocks[0][0][0] == 0 else message(0, T0)),
               Layout.learn(m.Float64MultiArray(data=[0.0]))]
    one = int(McapStream._sizes([(1, layouts[1])])[0])
    chunk = one * 40 if exact else 4096                 # (force_command alone: 40 fill it)
    out = []
    for by_block in (False, True):
        path = tmp_path / str(by_block) / "b"
        yamls = []
        with BagWriter(path, chunk_size=chunk) as bag:
            for t, msg in zip(topics, (message(0, T0), m.Float64MultiArray(data=[0.0]))):
                bag.add_topic(t, type(msg))
                bag.learn(t, msg)
            write = bag.block_writer(topics)
            for kinds, log, msgs in blocks:
                if by_block:
                    write(kinds, log, [[layouts[e].values(x) for k, x in zip(kinds, msgs)
                                        if k == e] for e in (0, 1)])
                else:
                    for e, t, msg in zip(kinds.tolist(), log.tolist(), msgs):
                        bag.write(topics[e], msg, t)
                yamls.append((path / "metadata.yaml").read_text())
            if by_block:
                n = bag.message_count
                none = [np.zeros((0, len(layouts[0].leaves))), np.zeros((0, 2))]
                for bad, match in (((np.array([0, 2]), np.array([now, now]), none),
                                    "kinds must index"),
                                   ((np.array([1, 1]), np.array([now, now - 1]),
                                     [none[0], np.zeros((2, 2))]), "never go back"),
                                   ((np.array([1]), np.array([now]), [none[0],
                                                                      np.zeros((1, 3))]),
                                    "shape"),
                                   ((np.array([1]), np.array([1.5]), none),
                                    "integer log times")):
                    with pytest.raises(InputError, match=match):
                        write(*bad)
                assert bag.message_count == n
        out.append(((path / "b_0.mcap").read_bytes(), yamls))
    assert len(out[0][0]) > 5 * chunk                # chunks enough to end inside blocks
    assert out[0] == out[1]


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(kinds=st.lists(st.integers(0, 1), min_size=2, max_size=40),
       steps=st.lists(st.integers(0, 3), min_size=40, max_size=40),
       bad=st.sampled_from([None, None, None, "kind", "back", "width", "count", "float"]))
def test_a_bad_block_is_refused_whole_and_a_good_one_reads_back(tmp_path_factory, kinds, steps,
                                                                bad):
    """Fuzzed blocks of force_command and setpoint rows, good or with one thing wrong (a
    kind that is no topic, a time that goes back, rows of the wrong width or count, times
    that are not integers): a good one is written and reads back in order, across chunk
    ends; a bad one is refused with InputError before anything is written, and the bag
    still closes and reads."""
    path = tmp_path_factory.mktemp("fuzz") / "b"
    with BagWriter(path, chunk_size=1024) as bag:
        topics = [FC, "/gripper/setpoint"]
        bag.add_topic(FC, m.Float64MultiArray)
        bag.add_topic(topics[1], m.Float64)
        bag.learn(FC, m.Float64MultiArray(data=[0.0]))
        bag.learn(topics[1], m.Float64(data=0.0))
        bag.write(topics[1], m.Float64(data=-1.0), T0)     # (the bag's start: a block
        write = bag.block_writer(topics)                   # after it goes all at once)
        k = np.array(kinds)
        log = T0 + np.cumsum(np.array(steps[:k.size], dtype=np.int64)) * 1000
        rows = [np.full(((k == e).sum(), len(bag.layout(t).leaves)), float(e))
                for e, t in enumerate(topics)]
        if bad == "kind":
            k[-1] = 2
        elif bad == "back":
            log[-1] = log[0] - 1
        elif bad == "width":
            rows[0] = np.zeros((rows[0].shape[0], rows[0].shape[1] + 1))
        elif bad == "count":
            rows[1] = np.zeros((rows[1].shape[0] + 1, rows[1].shape[1]))
        elif bad == "float":
            log = log.astype(float)
        if bad is None:
            write(k, log, rows)
        else:
            with pytest.raises(InputError):
                write(k, log, rows)
        assert bag.message_count == 1 + (k.size if bad is None else 0)
    got = [(g.topic, g.log_time_ns) for g in BagReader(path).messages()][1:]
    assert got == ([(topics[e], int(t)) for e, t in zip(k.tolist(), log.tolist())]
                   if bad is None else [])


def test_a_layouts_head_is_what_comes_before_the_row_or_none():
    """Layout.head: a multiarray's layout constants before its data when the data is the
    row a transport would send, None when it is not (another row, or a longer one)."""
    from flexgripper.recording.layout import Layout

    msg = m.Float64MultiArray(data=[0.5, 0.25])
    msg.layout.data_offset = 3
    layout = Layout.learn(msg)
    head = layout.head(msg, [0.5, 0.25])
    assert head is not None and tuple(head) + (0.5, 0.25) == layout.values(msg)
    assert 3.0 in head
    assert layout.head(msg, [0.5, 0.5]) is None
    assert layout.head(msg, [0.0] * (len(layout.values(msg)) + 1)) is None
