"""Replay analysis of recordings (flexgripper analyze): runs of the standalone device, files of
an independent writer in rosbag2's layout (rosbags), answers known beforehand, bad files."""

import json
import math
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from conftest import closed_loop_run

from flexgripper import msgs as m
from flexgripper.analysis import step_metrics
from flexgripper.recording.decoding import NotFastCDR, fast_decoders
from flexgripper.analysis.replay import Envelope, analyze
from flexgripper.cli import main
from flexgripper.errors import InputError
from flexgripper.recording import BagWriter
from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

T0 = 1_700_000_000_000_000_000


def held_rms(t, f, end):
    """RMS over time of a force held from each command to the next (and the last to end)."""
    dt = np.diff(np.r_[t, end])
    return math.sqrt(np.sum(f ** 2 * dt) / (end - t[0]))


SETPOINTS = [(0.01, 2e-5), (0.05, 3e-5), (0.09, 1e-5)]
END = 0.13


@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    """A closed-loop run of the standalone device; its own log is the known answer."""
    bag = tmp_path_factory.mktemp("cl") / "run"
    s = closed_loop_run(bag, SETPOINTS, END)
    return bag, s


def test_closed_loop_run_metrics_match_the_runs_own_log(closed_loop):
    bag, s = closed_loop
    a = analyze(bag)
    log = s.log.arrays()
    assert a.topics["point_c"] == "/gripper/point_c" and a.axis == "C.x"
    assert a.summary["topics"]["/gripper/point_c"]["count"] == log["t"].size == 131
    assert len(a.steps) == 3
    prev = 0.0
    ends = [SETPOINTS[1][0] - 1e-9, SETPOINTS[2][0] - 1e-9, END + 1e-9]
    for row, (t, v), end in zip(a.steps, SETPOINTS, ends):
        ref = step_metrics(log["t"], log["y"], t, v, start=prev, end_time=end)
        assert row["time"] == pytest.approx(t, abs=1e-12) and row["to"] == v
        assert row["overshoot"] == pytest.approx(ref.overshoot, abs=1e-9)
        assert row["settling_time"] == pytest.approx(ref.settling_time, abs=1e-12)
        assert row["rise_time"] == pytest.approx(ref.rise_time, rel=1e-9)
        assert row["steady_state_error"] == pytest.approx(ref.steady_state_error, abs=1e-6)
        prev = v
    # the spec of the controller holds on the recording too
    assert all(r["overshoot"] < 2 and r["settling_time"] < 0.01 for r in a.steps)
    # tracking error: setpoint - point C after the first setpoint, by hand
    t, y = log["t"], log["y"]
    # (a sample taken at the instant of a change is measured against the setpoint before)
    sp = np.select([t > SETPOINTS[2][0] + 1e-9, t > SETPOINTS[1][0] + 1e-9],
                   [SETPOINTS[2][1], SETPOINTS[1][1]], SETPOINTS[0][1])
    after = t > SETPOINTS[0][0] + 1e-9
    e = sp[after] - y[after]
    assert a.tracking["rms_error"] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-9)
    f = log["cmd"][:, 0]
    eff = a.effort["actuators"][0]
    assert a.effort["commands"] == f.size
    assert eff["rms"] == pytest.approx(held_rms(log["cmd_t"], f, a.summary["end_ns"] * 1e-9),
                                       rel=1e-9)
    assert eff["rms_of_commands"] == pytest.approx(math.sqrt(np.mean(f ** 2)), rel=1e-9)
    assert eff["peak"] == pytest.approx(np.abs(f).max(), rel=1e-12)
    assert eff["total_variation"] == pytest.approx(np.abs(np.diff(f)).sum(), rel=1e-9)
    # the device's own figures, from its last report (written at the end of the run)
    assert a.device["peak_stress_ratio"] == pytest.approx(s.device.sim.peak_stress_ratio,
                                                          rel=1e-5)
    assert a.device["saturation_events"] == 0 and a.device["refused_commands"] == 0
    assert a.controller["refused_setpoints"] == 0
    assert a.timing["period_mean"] == pytest.approx(1e-3) and a.timing["gaps"] == 0
    assert a.timing["period_jitter_std"] == pytest.approx(0.0, abs=1e-12)
    assert a.timing["real_time_factor_reported"]["mean"] > 0
    assert not a.truncated and a.problems == []


def test_resimulation_of_a_standalone_run_is_exact(closed_loop):
    bag, s = closed_loop
    a = analyze(bag, resimulate=True)
    r = a.resimulation
    assert r["samples"] == 131
    assert r["max_difference_of_peak"] < 1e-12       # same model, same engine: round-off
    # the model's peak stress (between samples too) bounds what the device reported
    assert r["model_peak_stress_ratio"] == pytest.approx(s.device.sim.peak_stress_ratio,
                                                         rel=1e-6)


def test_resimulation_against_another_device_shows_the_difference(closed_loop):
    """The run on the nominal gripper against the thin variant (~34 % more compliant)."""
    bag, _ = closed_loop
    a = analyze(bag, resimulate=True, mechanism="config/gripper_thin.yaml")
    r = a.resimulation
    assert 0.1 < r["max_difference_of_peak"] < 1.0
    assert r["fit_nrmse_percent"] < 90
    assert any("given" in n for n in a.notes)


def test_identification_from_a_closed_loop_recording(closed_loop):
    bag, s = closed_loop
    a = analyze(bag, identify=True)
    res = a.identification["result"]
    f1 = res["poles"][0]
    assert f1["frequency"] == pytest.approx(888.7, rel=2e-3)     # above the 500 Hz Nyquist
    assert res["dc_gain"] == pytest.approx(7.188e-4, rel=5e-3)
    assert res["fit"]["validation_nrmse_percent"] > 99


# ------------------------------------------------------------ an independent writer (rosbags)

def _rosbags_run(path, *, zeta=0.2, f_n=100.0, dt=1e-3, n=400, step_at=100, jitter=0.0,
                 extra_topic=False, ours=True, seed=0):
    """A rosbag2 MCAP bag written by rosbags: point C follows a known second-order step
    response to a setpoint change at sample ``step_at``; force commands are known."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as RosbagsWriter
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    rng = np.random.default_rng(seed)
    w = 2 * math.pi * f_n
    wd = w * math.sqrt(1 - zeta ** 2)
    x0, target = 0.075e-3, 2e-5
    stamps = T0 + np.round((np.arange(n) + rng.uniform(-jitter, jitter, n)) * dt * 1e9)
    stamps = stamps.astype(np.int64)
    tau = np.maximum(0.0, (stamps - stamps[step_at]) * 1e-9)
    resp = 1 - np.exp(-zeta * w * tau) * (np.cos(wd * tau) + zeta * w / wd * np.sin(wd * tau))
    y = np.where(np.arange(n) >= step_at, target * resp, 0.0)
    force = np.where(np.arange(n) >= step_at, 0.03, 0.0) + 0.001 * np.sin(np.arange(n))
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        if ours:
            pc = writer.add_connection("/gripper/point_c", "geometry_msgs/msg/PoseStamped",
                                       typestore=ts)
            fc = writer.add_connection("/gripper/force_command",
                                       "std_msgs/msg/Float64MultiArray", typestore=ts)
            sp = writer.add_connection("/gripper/setpoint", "std_msgs/msg/Float64",
                                       typestore=ts)
        if extra_topic or not ours:
            ch = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in range(n):
            t = int(stamps[k])
            if ours:
                if k == step_at:
                    writer.write(sp, t - 10_000, bytes(ts.serialize_cdr(
                        T["std_msgs/msg/Float64"](data=target), sp.msgtype)))
                header = T["std_msgs/msg/Header"](
                    stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                    frame_id="gripper_base")
                pose = T["geometry_msgs/msg/Pose"](
                    position=T["geometry_msgs/msg/Point"](x=x0 + y[k], y=9.71e-3, z=0.0),
                    orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
                writer.write(pc, t + 40_000, bytes(ts.serialize_cdr(
                    T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose), pc.msgtype)))
                cmd = T["std_msgs/msg/Float64MultiArray"](
                    layout=layout, data=np.array([force[k]], dtype=np.float64))
                writer.write(fc, t + 80_000, bytes(ts.serialize_cdr(cmd, fc.msgtype)))
            if (extra_topic or not ours) and k % 50 == 0:
                writer.write(ch, t + 90_000, bytes(ts.serialize_cdr(
                    T["std_msgs/msg/String"](data="hello"), ch.msgtype)))
    return {"t": stamps * 1e-9, "t_ns": stamps, "y": y, "force": force, "target": target,
            "step_time": stamps[step_at] * 1e-9 - 10e-6, "zeta": zeta, "f_n": f_n}


def test_rosbags_file_with_a_known_answer(tmp_path):
    truth = _rosbags_run(tmp_path / "bag", zeta=0.2, f_n=100.0, dt=1e-4, n=4000,
                         step_at=500, extra_topic=True)
    a = analyze(tmp_path / "bag")
    assert a.summary["ros_distro"] == "rosbags"      # what its writer put in metadata.yaml
    assert set(a.topics) == {"point_c", "force_command", "setpoint"}
    (row,) = a.steps
    z = truth["zeta"]
    assert row["overshoot"] == pytest.approx(100 * math.exp(-z * math.pi / math.sqrt(1 - z * z)),
                                             rel=2e-3)                    # 52.7 %
    w = 2 * math.pi * truth["f_n"]
    # 2 % settling of a second-order system: the last crossing of the band, by hand
    tt = np.linspace(0, 0.5, 500001)
    wd = w * math.sqrt(1 - z * z)
    r = 1 - np.exp(-z * w * tt) * (np.cos(wd * tt) + z * w / wd * np.sin(wd * tt))
    settle = tt[np.flatnonzero(np.abs(r - 1) > 0.02)[-1]]
    assert row["settling_time"] == pytest.approx(settle + 10e-6, abs=1.1e-4)  # one sample
    assert row["steady_state_error"] == pytest.approx(0.0, abs=1e-6)
    assert a.origin["value"] == pytest.approx(0.075e-3)   # no model: the first sample
    assert any("/chatter" in n for n in a.notes)          # unknown topic, said
    eff = a.effort["actuators"][0]
    cmd_t = truth["t_ns"] * 1e-9 + 80e-6 - T0 * 1e-9
    assert eff["rms"] == pytest.approx(held_rms(cmd_t, truth["force"], cmd_t[-1]), rel=1e-6)
    assert a.device["diagnostics_messages"] == 0
    assert any("no diagnostics" in n for n in a.notes)


def test_timing_jitter_of_the_device_is_measured(tmp_path):
    truth = _rosbags_run(tmp_path / "bag", dt=1e-3, n=2000, step_at=100, jitter=0.05)
    a = analyze(tmp_path / "bag")
    intervals = np.diff(truth["t_ns"]) * 1e-9
    assert a.timing["period_mean"] == pytest.approx(intervals.mean(), rel=1e-9)
    assert a.timing["period_jitter_std"] == pytest.approx(np.std(intervals, ddof=1), rel=1e-6)
    assert a.timing["period_max"] == pytest.approx(intervals.max(), rel=1e-9)


def test_file_with_none_of_our_topics(tmp_path):
    _rosbags_run(tmp_path / "bag", ours=False, n=100, step_at=10)
    with pytest.raises(InputError, match=r"holds none of flexgripper's topics.*"
                                         r"/chatter \(std_msgs/msg/String\)"):
        analyze(tmp_path / "bag")


# ------------------------------------------------------------------------------- bad files

def _write_ours(path, n=3000, chunk_size=4096):
    """Point C, force and a setpoint change with our writer, in small chunks."""
    with BagWriter(path, chunk_size=chunk_size) as bag:
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
        bag.add_topic("/gripper/setpoint", m.Float64, "reliable")
        for k in range(n):
            t = T0 + k * 1_000_000
            if k == 100:
                bag.write("/gripper/setpoint", m.Float64(data=1e-5), t - 1000)
            pc = m.PoseStamped()
            m.time_from_ns(t, pc.header.stamp)
            pc.header.frame_id = "gripper_base"
            pc.pose.position.x = 1e-5 * (1 - math.exp(-(k - 100) / 5.0)) if k >= 100 else 0.0
            pc.pose.orientation.w = 1.0
            bag.write("/gripper/point_c", pc, t)
            bag.write("/gripper/force_command", m.Float64MultiArray(data=[0.01]), t + 1000)


def test_truncated_file_is_analysed_up_to_its_last_complete_chunk(tmp_path):
    _write_ours(tmp_path / "bag")
    mcap = next((tmp_path / "bag").glob("*.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(0.6 * len(data))])
    a = analyze(tmp_path / "bag")
    assert a.truncated and "truncated" in a.problems[0]
    assert any("cut" in n for n in a.notes)
    n = a.timing["point_c_samples"]
    assert 1000 < n < 3000                           # most of it, not all
    (row,) = a.steps                                 # the step before the cut is analysed
    assert row["settling_time"] == pytest.approx(20e-3, abs=1.5e-3)   # 5 tau: 2 % band
    rc = main(["analyze", str(tmp_path / "bag")])
    assert rc == 0


@pytest.mark.parametrize("content, message", [
    (b"", "is empty"),
    (b"this is not a bag\n" * 10, "is not an MCAP file"),
])
def test_empty_and_not_mcap_files(tmp_path, capsys, content, message):
    p = tmp_path / "run.mcap"
    p.write_bytes(content)
    with pytest.raises(InputError, match=message):
        analyze(p)
    assert main(["analyze", str(p)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(p) in err


def test_missing_path_and_bad_options(tmp_path, capsys):
    assert main(["analyze", str(tmp_path / "nope")]) == 2
    assert "does not exist" in capsys.readouterr().err
    _write_ours(tmp_path / "bag", n=300)
    assert main(["analyze", str(tmp_path / "bag"), "--band", "2"]) == 2
    assert "--band" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "bag"), "--namespace", "left"]) == 2
    assert "no flexgripper topic under /left" in capsys.readouterr().err
    assert main(["analyze", str(tmp_path / "bag"), "--identify", "--frequency-hint", "x"]) == 2
    assert "--frequency-hint" in capsys.readouterr().err
    # no mechanism in the file and none given: re-simulation says what is missing
    assert main(["analyze", str(tmp_path / "bag"), "--resimulate"]) == 2
    assert "--mechanism" in capsys.readouterr().err


# ------------------------------------------------------------------------- CLI and memory

def test_cli_json_and_plots(closed_loop, tmp_path, capsys):
    bag, _ = closed_loop
    rc = main(["analyze", str(bag), "--json", "--resimulate", "--identify",
               "--plot", str(tmp_path / "plots")])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["steps"]) == 3 and out["resimulation"]["samples"] == 131
    assert out["identification"]["result"]["order"] == 2
    names = sorted(p.rsplit("/", 1)[-1] for p in out["files"])
    assert names == ["bode.png", "resimulation.png", "response.png"]
    for p in out["files"]:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert main(["analyze", str(bag)]) == 0
    text = capsys.readouterr().out
    assert "setpoint change" in text and "peak stress ratio" in text


def test_memory_does_not_grow_with_the_file(tmp_path):
    peaks = []
    for n in (4000, 24000):
        _write_ours(tmp_path / f"bag{n}", n=n, chunk_size=1 << 16)
        tracemalloc.start()
        a = analyze(tmp_path / f"bag{n}", step_window=1.0)
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
        assert a.timing["point_c_samples"] == n
    assert peaks[1] < 1.3 * peaks[0] + 200_000, peaks      # 6x the file, not 6x the memory


def test_envelope_keeps_extremes_and_mean_in_fixed_memory():
    rng = np.random.default_rng(2)
    y = rng.normal(size=100_003)
    y[77_777] = 9.0
    env = Envelope(capacity=64)
    for k, v in enumerate(y):
        env.add(k * 1e-3, v)
    arr = env.arrays()
    assert env.bins <= 64 and env.count == y.size
    assert arr["max"].max() == 9.0 and arr["min"].min() == y.min()
    width = env.width
    np.testing.assert_allclose(arr["mean"][:-1], y[:width * (env.bins - 1)]
                               .reshape(-1, width).mean(axis=1), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(arr["t"], np.arange(env.bins) * width * 1e-3)


def _envelope_state(env):
    a = env.arrays()
    return repr((env.width, env.bins, env.count, env._open, env._ot, env._olo, env._ohi,
                 env._osum, [a[k].tolist() for k in sorted(a)]))


@settings(max_examples=200, deadline=None)
@given(capacity=st.integers(2, 12),
       ys=st.lists(st.sampled_from([0.0, -0.0, 1.0, -1.0, 2.5, math.nan]) |
                   st.floats(-1e3, 1e3), max_size=300),
       cuts=st.lists(st.integers(0, 300), max_size=5))
def test_envelope_extended_by_stretches_is_added_one_by_one_to_the_bit(capacity, ys, cuts):
    """Envelope.extend (the in-process run's log, thousands at once): the same bins,
    extremes (the first of equal ones: -0.0 and 0.0), sums in order, merges and open bin
    as add of each in turn, wherever the stretches are cut; a NaN too."""
    ts = np.cumsum(np.linspace(0.5, 1.5, len(ys))) if ys else np.empty(0)
    a, b = Envelope(capacity), Envelope(capacity)
    for t, y in zip(ts.tolist(), ys):
        a.add(t, y)
    cuts = sorted(min(c, len(ys)) for c in cuts)
    for lo, hi in zip([0] + cuts, cuts + [len(ys)]):
        b.extend(ts[lo:hi], np.array(ys[lo:hi], dtype=float))
    assert _envelope_state(a) == _envelope_state(b)


# ------------------------------------------------------------------------------ fast CDR

def _general(ros_type, data):
    from mcap_ros2.decoder import DecoderFactory
    from mcap.records import Schema

    cls = m.MESSAGE_TYPES[ros_type]
    schema = Schema(id=1, name=ros_type, encoding="ros2msg", data=cls.FULL_TEXT.encode())
    return DecoderFactory().decoder_for("cdr", schema)(data)


@pytest.mark.parametrize("little_endian", [True, False])
def test_fast_decoders_agree_with_the_general_decoder(little_endian):
    """Bytes from rosbags' serializer (either byte order) decode to the same values, the
    first of a shape through the typestore, the next through the learnt layout."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    stamp = T["builtin_interfaces/msg/Time"](sec=1700000000, nanosec=123456789)
    header = T["std_msgs/msg/Header"](stamp=stamp, frame_id="gripper_base")
    pose = T["geometry_msgs/msg/PoseStamped"](header=header, pose=T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=1.5e-5, y=9.71e-3, z=-1.0),
        orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.01, w=0.99995)))
    dim = T["std_msgs/msg/MultiArrayDimension"](label="actuators", size=2, stride=2)
    arr = T["std_msgs/msg/Float64MultiArray"](
        layout=T["std_msgs/msg/MultiArrayLayout"](dim=[dim], data_offset=0),
        data=np.array([0.25, -1e-3]))
    js = T["sensor_msgs/msg/JointState"](header=header, name=["a_x", "bb_theta"],
                                         position=np.array([1.0, 2.0]),
                                         velocity=np.array([3.0, 4.0]),
                                         effort=np.array([5.0, 6.0]))
    fl = T["std_msgs/msg/Float64"](data=2e-5)
    cases = [(pose, "geometry_msgs/msg/PoseStamped"), (arr, "std_msgs/msg/Float64MultiArray"),
             (js, "sensor_msgs/msg/JointState"), (fl, "std_msgs/msg/Float64")]
    decoders = fast_decoders()
    for msg, name in cases:
        for k in range(3):            # the first through the typestore, then by the layout
            if k and hasattr(msg, "header"):
                msg.header.stamp.nanosec += k
            elif k:
                msg.data = msg.data + k
            data = bytes(ts.serialize_cdr(msg, name, little_endian=little_endian))
            fast = decoders[name](data)
            _agrees(fast, ts.deserialize_cdr(data, name), name)
            if little_endian:         # the general decoder (mcap-ros2-support) reads LE
                _agrees(fast, _general(name, data), name)
        assert len(decoders[name].layouts) == 1
    # another layout of the type, or not CDR: refused, the general decoder takes it
    with pytest.raises(NotFastCDR):
        decoders["std_msgs/msg/Float64"](b"\x00\x01\x00\x00" + b"\x00" * 12)
    with pytest.raises(NotFastCDR):
        decoders["geometry_msgs/msg/PoseStamped"](b"\x00\x07\x00\x00" + b"\x00" * 80)
    with pytest.raises(NotFastCDR):          # a Float64 padded with a float64 more
        decoders["std_msgs/msg/Float64"](bytes(ts.serialize_cdr(fl, "std_msgs/msg/Float64"))
                                         + b"\x00" * 8)


def _agrees(fast, g, name):
    if name.endswith("PoseStamped"):
        p, o = g.pose.position, g.pose.orientation
        assert fast.stamp_ns == g.header.stamp.sec * 10**9 + g.header.stamp.nanosec
        assert fast.frame_id == g.header.frame_id
        assert (fast.x, fast.y, fast.z, fast.qx, fast.qy, fast.qz, fast.qw) == (
            p.x, p.y, p.z, o.x, o.y, o.z, o.w)
    elif name.endswith("MultiArray"):
        assert list(fast) == list(g.data)
    elif name.endswith("JointState"):
        assert fast[0] == g.header.stamp.sec * 10**9 + g.header.stamp.nanosec
        assert fast[1] == tuple(g.name) and list(fast[2]) == list(g.position)
        assert list(fast[3]) == list(g.velocity) and list(fast[4]) == list(g.effort)
    else:
        assert fast == g.data


@pytest.mark.parametrize("mechanism", ["gripper.yaml", "gripper_piezo.yaml"])
def test_the_motion_between_samples_needs_only_the_modes_its_grid_follows(mechanism):
    """The re-simulation between the samples keeps the modes up to 10 / fine_dt and the
    static share of the others: every mode's fine samples within 1e-11 and the peak
    stress within 1e-12, under commands that step every 1 ms, with a third of the modes."""
    from flexgripper.analysis.resim import between_engine, between_samples
    from flexgripper.dynamics import Engine
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    model = load_model(config_path(mechanism))
    full, kept = Engine.build(model, full=True), between_engine(model, 1e-5)
    assert kept.omega.size * 3 <= full.omega.size
    assert kept.omega.max() <= 2 * np.pi * 1e6 < full.omega.max()
    rng = np.random.default_rng(3)
    cmd_t = np.arange(0.0, 0.1, 1e-3)
    top = float(model.force_limits[0][1])
    cmd = rng.uniform(0, 0.2 * top, (cmd_t.size, 1))
    a, b = (between_samples(e, cmd_t, cmd, 0.1, 1e-5, [(0.0, 0.1)]) for e in (full, kept))
    ya, yb = a.windows[0][1], b.windows[0][1]
    assert ya.size == yb.size > 9000
    assert np.abs(yb - ya).max() <= 1e-11 * np.abs(ya).max()
    assert b.peak_stress_ratio == pytest.approx(a.peak_stress_ratio, rel=1e-12)


def test_between_samples_streams_what_one_batch_gives():
    """The chunked pass equals one batch of the same commands: the windows' samples, the
    peak stress, and a picture whose bins bound the motion; its memory does not grow with
    the run (a chunk at a time)."""
    from flexgripper.analysis.resim import between_samples, resimulate
    from flexgripper.dynamics import Engine
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    eng = Engine.build(load_model(config_path("gripper.yaml")))
    rng = np.random.default_rng(5)
    cmd_t = np.arange(0.0, 0.2, 1e-3)
    cmd = rng.uniform(0, 0.05, (cmd_t.size, 1))
    ref = resimulate(eng, cmd_t, cmd, 0.2, 1e-5)
    got = between_samples(eng, cmd_t, cmd, 0.2, 1e-5, [(0.01, 0.05), (0.12, 0.2)],
                          max_window=0.03, bins=500, chunk=1000)
    for (a, b), (t, y) in zip([(0.01, 0.04), (0.12, 0.15)], got.windows):
        w = (ref.time >= a - 1e-12) & (ref.time <= b + 1e-12)
        np.testing.assert_allclose(t, ref.time[w], rtol=0, atol=1e-12)
        # (atol: 1e-12 of the peak, for the samples that cross zero)
        np.testing.assert_allclose(y, ref.outputs[0][w], rtol=1e-9,
                                   atol=1e-12 * np.abs(ref.outputs[0]).max())
    assert got.peak_stress_ratio == pytest.approx(float(ref.stress.max()), rel=1e-9)
    pic = got.picture
    assert pic["t"].size <= 500 + 20
    assert pic["lo"].min() == pytest.approx(ref.outputs[0].min(), rel=1e-9)
    assert pic["hi"].max() == pytest.approx(ref.outputs[0].max(), rel=1e-9)
    assert np.all(pic["lo"] <= pic["mean"]) and np.all(pic["mean"] <= pic["hi"])

    def peak_mb(duration):
        tracemalloc.start()
        between_samples(eng, np.arange(0.0, duration, 1e-3),
                        np.full((int(round(duration / 1e-3)), 1), 0.02), duration, 1e-5,
                        [(0.0, duration)], max_window=0.01, chunk=1 << 10)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        return peak / 1e6
    short, long = peak_mb(2.0), peak_mb(16.0)
    assert long < 1.5 * short + 2.0, (short, long)       # 8x the run, not 8x the memory


def test_interval_quantiles_in_constant_memory():
    """The streaming quantiles of the sample intervals against numpy's on the same values:
    within a bin (1.2 %), and exact for a clock's exact period."""
    from flexgripper.analysis.accumulators import Quantiles as _Quantiles

    rng = np.random.default_rng(2)
    x = np.concatenate([1e-3 + 20e-6 * rng.standard_normal(20000),
                        rng.uniform(1.5e-3, 40e-3, 150)])
    q = _Quantiles()
    for v in x:
        q.add(float(v))
    for p in (0.01, 0.5, 0.99, 0.999):
        assert q.quantile(p) == pytest.approx(np.quantile(x, p), rel=0.012)
    exact = _Quantiles()
    for _ in range(100):
        exact.add(1e-3)
    assert exact.quantile(0.5) == 1e-3 and exact.quantile(0.999) == 1e-3
    assert _Quantiles().quantile(0.5) is None


def test_a_corrupt_chunk_is_reported_counted_and_refused_unless_allowed(closed_loop, tmp_path,
                                                                         capsys):
    """One flipped byte in a chunk of the closed-loop bag: the analysis names the chunk,
    counts what each topic lost, and the commands exit 2 unless --allow-damaged."""
    import shutil

    from mcap.reader import make_reader

    bag, _ = closed_loop
    damaged = tmp_path / "damaged"
    shutil.copytree(bag, damaged)
    mcap = next(damaged.glob("*.mcap"))
    with open(mcap, "rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) >= 1
    data = bytearray(mcap.read_bytes())
    c = chunks[0]
    data[c.chunk_start_offset + c.chunk_length // 2] ^= 0xFF
    mcap.write_bytes(bytes(data))

    clean = analyze(bag)
    a = analyze(damaged)
    assert not clean.damaged and clean.lost_messages == {}
    assert a.damaged and a.lost_messages["/gripper/point_c"] > 0
    assert any("corrupt" in p for p in a.problems)
    assert any("/gripper/point_c:" in p and "lost" in p for p in a.problems)
    assert a.to_dict()["damaged"] is True
    assert main(["analyze", str(damaged)]) == 2
    out, err = capsys.readouterr()
    assert "problem:" in out and "--allow-damaged" in err
    assert main(["analyze", str(damaged), "--allow-damaged"]) == 0
    capsys.readouterr()
    assert main(["identify", str(damaged)]) == 2
    assert "damaged" in capsys.readouterr().err


def test_a_windowed_run_log_keeps_what_the_metrics_need_and_pictures_the_rest():
    """A run that keeps only its step windows, with the motion between the samples
    re-simulated while it goes, against the same run keeping everything and re-simulated
    afterwards: the windows' samples, each segment's peak force, pictures that bound
    every sample, and the same between-samples result."""
    from flexgripper.analysis.resim import BetweenSamples, between_samples
    from flexgripper.dynamics import Engine
    from flexgripper.standalone import RunLog

    windows = [(0.01, 0.03), (0.05, 0.07), (0.09, 0.11)]

    def one(log):       # (the driver ideal: the log's commands are the forces held)
        s = Standalone(params=sim_parameters(overrides={"actuators": "ideal"}),
                       controller=controller_parameters(), log=log)
        for t, v in SETPOINTS:
            s.setpoint_at(t, v)
        live = BetweenSamples(Engine.build(s.model), END, windows, 1e-5, bins=300)
        s.command_listeners.append(live.add)
        s.run(END)
        return s, live.finish()

    full, _ = one(None)
    part, live = one(RunLog(keep=windows, segments=[t for t, _ in SETPOINTS]))
    a, b = full.log.arrays(), part.log.arrays()
    inside = np.zeros(a["t"].size, dtype=bool)
    for lo, hi in windows:
        inside |= (a["t"] >= lo) & (a["t"] <= hi)
    np.testing.assert_array_equal(b["t"], a["t"][inside])
    np.testing.assert_array_equal(b["y"], a["y"][inside])
    assert b["t"].size < 0.7 * a["t"].size
    ends = [t for t, _ in SETPOINTS[1:]] + [END + 1]
    for (t, _), e, peak in zip(SETPOINTS, ends, part.log.segment_peak):
        w = (a["cmd_t"] >= t) & (a["cmd_t"] < e)
        assert peak == list(a["cmd"][w].max(axis=0))
    assert part.log.peak_force == list(a["cmd"].max(axis=0))
    for env, (t, y) in ((part.log.y_picture, (a["t"], a["y"])),
                        (part.log.force_picture, (a["cmd_t"], a["cmd"][:, 0]))):
        p = env.arrays()
        assert p["min"].min() == y.min() and p["max"].max() == y.max()
        i = np.searchsorted(p["t"], t, side="right") - 1      # each sample's bin
        assert np.all(p["min"][i] <= y) and np.all(y <= p["max"][i])
    after = between_samples(Engine.build(full.model), a["cmd_t"], a["cmd"], END, 1e-5,
                            windows, bins=300)
    assert live.peak_stress_ratio == after.peak_stress_ratio > 0
    for (t1, y1), (t2, y2) in zip(live.windows, after.windows):
        np.testing.assert_array_equal(t1, t2)
        np.testing.assert_array_equal(y1, y2)


def test_between_samples_irregular_intervals_equal_a_fine_batch():
    """Commands at irregular instants (a jittered recording, on the 10 us grid so that a
    10 us batch is exact): short runs of one length go through the uniform grid, long runs
    through the instant maps, and both give what one 10 us batch gives."""
    from flexgripper.analysis.resim import between_samples, resimulate
    from flexgripper.dynamics import Engine
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    eng = Engine.build(load_model(config_path("gripper.yaml")))
    rng = np.random.default_rng(11)
    steps = np.r_[rng.choice([90, 100, 110], 60), np.full(60, 100)]   # x 10 us
    cmd_t = np.r_[0.0, np.cumsum(steps)[:-1]] * 1e-5
    cmd = rng.uniform(0, 0.05, (cmd_t.size, 1))
    T = float(np.sum(steps)) * 1e-5
    ref = resimulate(eng, cmd_t, cmd, T, 1e-5)
    got = between_samples(eng, cmd_t, cmd, T, 1e-5, [(0.0, T)], max_window=T, chunk=50)
    t, y = got.windows[0]
    np.testing.assert_allclose(t, ref.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(y, ref.outputs[0], rtol=1e-9, atol=1e-15)
    assert got.peak_stress_ratio == pytest.approx(float(ref.stress.max()), rel=1e-9)


def test_between_samples_takes_commands_in_arrays_as_one_by_one():
    """``add_many`` against ``add`` one by one, on commands in batches of random sizes:
    some out of order, some not finite, one after the end. The same batches (their edges
    change the last bits, as another chunk shows) and so the same samples, peak and
    picture, to the bit."""
    from flexgripper.analysis.resim import BetweenSamples, between_engine
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    eng = between_engine(load_model(config_path("gripper.yaml")), 1e-5)
    rng = np.random.default_rng(3)
    n, T = 400, 0.4
    t = np.arange(n) * 1e-3 + rng.choice([0.0, 2e-5], n)
    t[[50, 51, 200]] = t[[50, 51, 200]] - 3e-3                 # back in time
    f = rng.uniform(0, 0.05, (n, 1))
    f[[10, 300]], f[77] = np.nan, np.inf
    t[-1] = T + 1e-3                                           # after the end

    def run(many: bool, chunk: int):
        b = BetweenSamples(eng, T, [(0.0, 0.12), (0.25, T)], 1e-5, bins=200, chunk=chunk)
        if many:
            cuts = np.r_[0, np.sort(rng.choice(np.arange(1, n), 30, replace=False)), n]
            b.add_many([], np.zeros((0, 1)))
            for a, z in zip(cuts[:-1], cuts[1:]):
                b.add_many(t[a:z], f[a:z])
        else:
            for ti, fi in zip(t, f):
                b.add(float(ti), fi.tolist())
        return b.finish()

    def same(x, y):
        assert x.peak_stress_ratio == y.peak_stress_ratio
        for (t1, y1), (t2, y2) in zip(x.windows, y.windows):
            np.testing.assert_array_equal(t1, t2)
            np.testing.assert_array_equal(y1, y2)
        for k in x.picture:
            np.testing.assert_array_equal(x.picture[k], y.picture[k])

    one = run(False, 37)
    same(run(True, 37), one)
    other = run(False, 64)
    assert any(not np.array_equal(a[1], b[1]) for a, b in zip(other.windows, one.windows))
    with pytest.raises(ValueError, match="finite"):
        BetweenSamples(eng, T, [(0.0, T)], 1e-5).add_many([np.nan], [[0.01]])


def test_a_step_row_is_a_dataclass_that_reads_as_its_json_row(closed_loop):
    from flexgripper.analysis.metrics import StepMetrics, StepRow

    bag, _ = closed_loop
    row = analyze(bag).steps[0]
    assert isinstance(row, StepRow) and isinstance(row.metrics, StepMetrics)
    assert list(row) == ["time", "from", "to", "window", "samples", "rise_time", "overshoot",
                         "settling_time", "steady_state_error", "steady_state_error_abs",
                         "peak", "final"]
    assert row["overshoot"] == row.metrics.overshoot and row.get("note") is None
    bare = StepRow(0.5, 1e-5, 1e-5, 0.1, 4, note="no change")
    assert dict(bare) == {"time": 0.5, "from": 1e-5, "to": 1e-5, "window": 0.1,
                          "samples": 4, "note": "no change"}
    assert "overshoot" not in bare


def test_a_reset_of_the_device_splits_the_step_it_cuts(tmp_path):
    """A lockstep run reset twice while it holds 20 um, 20 ms apart (the diagnostics come
    at 1 Hz: the device reports each reset at once), then asked for 40 um 10 ms after the
    second: the analysis ends each step at the newest sample before a reset and analyses
    what follows as a step of its own, from rest back to the setpoint in force; the
    device's report counts the resets, and the re-simulation starts again from rest at
    each (test_resets)."""
    bag = tmp_path / "reset"
    run = Standalone(params=sim_parameters(overrides={"step_mode": "lockstep"}),
                     controller=controller_parameters(), record=bag)
    run.setpoint_at(0.01, 2e-5)
    run.setpoint_at(0.1005, 4e-5)
    for t in (0.06, 0.08):
        run.run(t)
        assert run.bus.call("/gripper/gripper_sim/reset")[0]
    run.run(0.2)
    run.close()
    a = analyze(bag, resimulate=True)
    rows = np.array([(r.time, r.start, r.target, r.samples) for r in a.steps])
    np.testing.assert_allclose(rows, [(0.01, 0.0, 2e-5, 50),      # t = 0.011 .. 0.060
                                      (0.06, 0.0, 2e-5, 20),      # 0.061 .. 0.080
                                      (0.08, 0.0, 2e-5, 20),      # 0.081 .. 0.100
                                      (0.1005, 2e-5, 4e-5, 100)],  # 0.101 .. 0.200
                               rtol=1e-9, atol=1e-15)
    first, second, third, fourth = a.steps
    assert first.note == "ended by a reset of the device at 0.06 s"
    assert second.note.startswith("from rest after a reset") and "at 0.08 s" in second.note
    assert third.note == "from rest after a reset of the device"
    assert fourth.note is None and abs(fourth.metrics.final - 4e-5) < 0.01 * 4e-5
    assert first.metrics.settling_time < 0.02                 # the step itself was clean
    assert second.metrics.overshoot > 0.5                     # the recovery from rest
    assert a.device["resets"] == 2
    assert a.resimulation["stretches"] == 3
    assert a.resimulation["max_difference_of_peak"] < 1e-12


def test_the_resimulation_is_the_same_to_the_bit_on_one_blas_thread_or_many():
    """The re-simulation keeps BLAS on one thread: the same fine samples and peak stress
    whatever the threads BLAS is given around it (numpy 1.26's OpenBLAS sums a product
    otherwise with two threads than with one)."""
    from threadpoolctl import threadpool_limits

    from flexgripper.analysis.resim import between_engine, between_samples
    from flexgripper.mechanism import load_model
    from flexgripper.paths import config_path

    model = load_model(config_path("gripper.yaml"))
    eng = between_engine(model, 1e-5)
    rng = np.random.default_rng(8)
    t = np.arange(3000) * 1e-3
    f = np.repeat(rng.uniform(0.0, 0.05, 30), 100)[:, None]
    out = []
    for threads in (1, 2, 4):
        with threadpool_limits(limits=threads, user_api="blas"):
            out.append(between_samples(eng, t, f, 3.0, 1e-5, [(0.1, 0.7), (2.0, 2.4)]))
    for other in out[1:]:
        assert other.peak_stress_ratio == out[0].peak_stress_ratio > 0
        for (ta, ya), (tb, yb) in zip(out[0].windows, other.windows):
            assert ya.size > 30_000 and np.array_equal(ta, tb) and np.array_equal(ya, yb)
