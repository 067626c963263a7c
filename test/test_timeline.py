"""One timeline of a recording (flexgripper.recording.timeline): identification's view
(load_recording) and the analysis' view (analyze) give the same instants for the same
messages, and the instants mean what the device did: a command logged after sample k acts
over [t_k, t_k+1), a setpoint is dated by when it was published, not received."""

import numpy as np
import pytest
from conftest import closed_loop_run

from flexgripper import msgs as m
from flexgripper.analysis.replay import analyze
from flexgripper.control.recorded import load_recording, on_grid, read_recording
from flexgripper.errors import InputError
from flexgripper.recording import BagReader, BagWriter
from flexgripper.recording.timeline import (Clock, build_timeline, command_slots, fit_grid,
                                            held)

SETPOINTS = [(0.01, 2e-5), (0.05, 3e-5)]


def views(bag):
    """(the timeline identification reads, load_recording's data, the analysis)."""
    rec = read_recording(BagReader(bag), setpoint_topic="/gripper/setpoint")
    return rec, load_recording(bag), analyze(bag)


def assert_same_instants(rec, a):
    """The analysis dates every command and setpoint where identification's timeline does."""
    tl = rec.timeline
    force = a.series["force"]
    assert a.series["y_bin_width"] == 1 and force["t"].size == tl.command_t.size
    np.testing.assert_array_equal(force["t"], tl.command_t)
    np.testing.assert_array_equal(force["mean"], rec.force)
    np.testing.assert_array_equal(a.series["setpoint"][:, 0], tl.setpoint_t)
    np.testing.assert_array_equal(a.series["y"]["t"], tl.sample_t)
    values = a.series["setpoint"][:, 1]
    changes = tl.setpoint_t[np.r_[True, values[1:] != values[:-1]]]
    assert [r["time"] for r in a.steps] == changes.tolist()


# ------------------------------------------------------------- a run of the standalone device

@pytest.fixture(scope="module")
def closed_loop(tmp_path_factory):
    bag = tmp_path_factory.mktemp("tl") / "run"
    return bag, closed_loop_run(bag, SETPOINTS, 0.08).log.arrays()


def test_a_standalone_run_has_one_timeline(closed_loop):
    bag, log = closed_loop
    rec, data, a = views(bag)
    assert_same_instants(rec, a)
    tl = rec.timeline
    # the device's own log: samples at their stamps, commands at their arrival
    np.testing.assert_allclose(tl.sample_t, log["t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tl.command_t, log["cmd_t"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(tl.setpoint_t, [t for t, _ in SETPOINTS], rtol=0, atol=1e-12)
    # zero-order hold: the force the device held from t_k to t_k+1 is the command it had
    # at t_k (the controller's reply to sample k), which is what identification holds there
    held = log["cmd"][np.searchsorted(log["cmd_t"], log["t"] + 1e-9, side="right") - 1, 0]
    g = on_grid(rec)
    np.testing.assert_array_equal(g.u, held)
    # load_recording holds it as the device's driver did: on the 16-bit DAC's levels
    from flexgripper.actuation import Driver, DriverSpec

    levels = Driver([(0.0, 0.5)], DriverSpec()).level
    np.testing.assert_array_equal(data.u, [levels([f])[0] for f in held])
    assert data.provenance["driver"]["dac_bits"] == 16
    assert np.max(np.abs(data.u - held)) <= 0.5 * 0.5 / (2 ** 16 - 1) * (1 + 1e-9)
    np.testing.assert_array_equal(g.command_slot, np.arange(tl.command_t.size))


# ------------------------------------------------ a bag received out of order, with jitter

T0 = 1_700_000_000_000_000_000
DT = 1_000_000                   # [ns] point C's period
N = 120
LOST = (40, 41, 42)              # samples the recorder lost (the controller had them)
SP_AT = 60                       # a setpoint published 0.3 periods after sample 60
DELAY = 3_050_000                # [ns] point C's transport delay: over 3 periods


def write_jittery(path, seed=3):
    """The device on simulated time (stamps from 0, +-50 us jitter); point C reaches the
    recorder 3 periods late (+-20 us); the controller's reply to sample k (force k + 1)
    is logged 0.1-0.2 periods after sample k; a setpoint reaches the recorder at once, so
    it is logged before three samples that were published before it."""
    rng = np.random.default_rng(seed)
    stamp = (np.arange(N) * DT + rng.integers(-50_000, 50_000, N)).astype(np.int64)
    log = T0 + stamp + DELAY + rng.integers(-20_000, 20_000, N)
    pub = T0 + stamp + 5_000
    rows = []
    for k in range(N):
        if k not in LOST:
            pc = m.PoseStamped()
            m.time_from_ns(int(stamp[k]), pc.header.stamp)
            pc.header.frame_id = "gripper_base"
            pc.pose.position.x = 1e-6 * k
            pc.pose.orientation.w = 1.0
            rows.append(("/gripper/point_c", pc, int(log[k]), int(pub[k])))
        reply = int(log[k]) + int(rng.integers(100_000, 200_000))
        rows.append(("/gripper/force_command", m.Float64MultiArray(data=[k + 1.0]), reply,
                     reply - 20_000))
    sp_pub = int(pub[SP_AT]) + 300_000
    rows.append(("/gripper/setpoint", m.Float64(data=1e-5), sp_pub + 50_000, sp_pub))
    rows.sort(key=lambda r: r[2])                  # the file in the recorder's order
    with BagWriter(path) as bag:
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
        bag.add_topic("/gripper/setpoint", m.Float64, "reliable")
        for topic, msg, log_ns, pub_ns in rows:
            bag.write(topic, msg, log_ns, pub_ns)
    return {"stamp": stamp, "log": log, "pub": pub, "sp_pub": sp_pub}


def test_a_jittery_out_of_order_bag_has_one_timeline(tmp_path):
    truth = write_jittery(tmp_path / "bag")
    rec, data, a = views(tmp_path / "bag")
    assert_same_instants(rec, a)
    tl = rec.timeline
    got = np.array([k for k in range(N) if k not in LOST])
    assert tl.stamps and tl.restarts == 0
    np.testing.assert_array_equal(tl.sample_ns, truth["stamp"][got] - truth["stamp"][0])
    # the setpoint: between the samples published around it, though logged before three
    # samples published earlier (its log time would date it 3 periods early)
    frac = (truth["sp_pub"] - truth["pub"][SP_AT]) / (truth["pub"][SP_AT + 1]
                                                      - truth["pub"][SP_AT])
    t_sp = (truth["stamp"][SP_AT] + frac * (truth["stamp"][SP_AT + 1]
                                             - truth["stamp"][SP_AT]) - truth["stamp"][0])
    assert tl.setpoint_t[0] == pytest.approx(t_sp * 1e-9, abs=1e-12)
    (row,) = a.steps
    assert row["time"] == tl.setpoint_t[0]
    # zero-order hold: the reply to sample k (force k + 1) acts over [t_k, t_k+1), in the
    # recorder's lost samples too (their slots by interpolated log times)
    assert data.n == N and data.missing == len(LOST)
    np.testing.assert_array_equal(data.u, np.arange(N) + 1.0)
    assert data.dt == pytest.approx(DT * 1e-9, rel=1e-3)
    # each command dated inside the period it acts over (between the samples logged around)
    cmd_k = (rec.force - 1).astype(int)
    for i, k in enumerate(cmd_k):
        if k in LOST or k + 1 in LOST or k + 1 >= N:
            continue
        lo, hi = (truth["stamp"][[k, k + 1]] - truth["stamp"][0]) * 1e-9
        assert lo <= tl.command_t[i] <= hi, (k, lo, tl.command_t[i], hi)


# ------------------------------------------------------------------------- the rules alone

def test_zero_order_hold_slot_of_a_command_logged_after_sample_k():
    """Samples at 0, 10, 30, 40 ms (the one at 20 lost); a command logged after sample k
    (or at its log time) acts from slot k; one before every sample from slot 0."""
    t = np.array([0, 10, 30, 40]) * 1_000_000
    grid = fit_grid(t)
    assert grid.n == 5 and grid.dt == pytest.approx(0.01)
    np.testing.assert_array_equal(grid.slot, [0, 1, 3, 4])
    cmds = np.array([-1, 0, 9.9, 10, 19.99, 20, 29.99, 30, 41, 49.99, 50]) * 1_000_000
    np.testing.assert_array_equal(command_slots(grid, t, cmds.astype(np.int64)),
                                  [0, 0, 0, 1, 1, 2, 2, 3, 4, 4, 5])      # 5: after the grid
    np.testing.assert_array_equal(held([0, 1, 1, 3, 5], [1.0, 2.0, 3.0, 4.0, 5.0], 5, -1.0),
                                  [1.0, 3.0, 3.0, 4.0, 4.0])


def test_clock_restart_is_joined_and_events_wait_for_the_next_sample():
    dated = []
    c = Clock()
    for k in range(150):                             # 1 ms, then a reset to 0 at k = 150
        c.sample(k * 1_000_000, 10**9 + k * 1_000_000)
    c.at_log(10**9 + 149_500_000, lambda t, arg: dated.append((t, arg)), "half-way")
    assert dated == []                               # dated when the next sample arrives
    t = c.sample(0, 10**9 + 150_000_000)
    assert c.restarts == 1 and t == pytest.approx(0.150)     # one period on
    assert dated == [(pytest.approx(0.1495), "half-way")]
    assert c.sample(1_000_000, 10**9 + 151_000_000) == pytest.approx(0.151)
    c.at_publish(0, 10**9 + 153_000_000, lambda t, arg: dated.append((t, arg)), "after")
    c.close()                                        # after the last sample: slope 1
    assert dated[-1] == (pytest.approx(0.153), "after")


def test_stampless_samples_are_dated_by_their_log_times():
    tl = build_timeline([("sample", 0, 5_000 + k * 2_000_000, 0) for k in range(5)]
                        + [("command", 0, 5_000 + 3_000_000, 0)])
    assert not tl.stamps
    np.testing.assert_array_equal(tl.sample_t, np.arange(5) * 2e-3)
    assert tl.command_t[0] == pytest.approx(3e-3)
    with pytest.raises(InputError, match="message kind must be sample, command or setpoint"):
        build_timeline([("pose", 0, 0, 0)])
    with pytest.raises(InputError, match="do not advance"):
        fit_grid([0, 0, 0])
    # no sample at all: dated from the recording's start
    assert build_timeline([("command", 0, 7, 0)], origin_ns=2).command_t[0] == pytest.approx(5e-9)


def test_events_wait_for_the_next_sample_in_bounded_memory(monkeypatch):
    """When point C stops (or never starts) while commands go on, at most MAX_WAITING
    events wait for a sample; the oldest are dated as after the last sample, which is the
    date the end of the recording would give them, and they are counted."""
    from flexgripper.recording import timeline

    monkeypatch.setattr(timeline, "MAX_WAITING", 50)
    clock, got, longest = Clock(origin_ns=0), [], 0
    for k in range(10):
        clock.sample(k * 1_000_000, 5_000 + k * 1_000_000)
    for k in range(200):                   # the samples stopped; commands keep coming
        clock.at_log(10_000_000 + k * 1_000_000, lambda t, a: got.append((t, a)), k)
        longest = max(longest, len(clock._by_log))
    clock.close()
    assert longest <= 51 and clock.early == 150
    assert [a for _, a in got] == list(range(200))
    want = [(9_000_000 + (10_000_000 + k * 1_000_000 - 9_005_000)) * 1e-9 for k in range(200)]
    np.testing.assert_allclose([t for t, _ in got], want, rtol=0, atol=1e-15)


# ------------------------------------------------------------------ corrupt input, named

def rewritten(src, dst, mutate):
    """A copy of the bag ``src`` at ``dst`` with ``mutate(topic, msg, k)`` (k: the message's
    index on its topic) applied to each message (returns the message to write)."""
    import copy

    reader = BagReader(src)
    counts: dict = {}
    with BagWriter(dst, metadata=reader.run_metadata()) as bag:
        for topic, info in reader.summary().topics.items():
            bag.add_topic(topic, info.type)
        for msg in reader.messages():
            k = counts[msg.topic] = counts.get(msg.topic, -1) + 1
            bag.write(msg.topic, mutate(msg.topic, copy.deepcopy(msg.msg), k),
                      msg.log_time_ns, msg.publish_time_ns)
    return dst


def test_stamps_jumping_by_decades_are_refused_naming_the_topic(tmp_path):
    """Point C's stamps alternating between 0 and 2**31 - 1 s: each jump back is a restart
    joined on one time line, which leaves 64-bit nanoseconds after a few -- an error naming
    the topic and its stamps, not an OverflowError."""
    with BagWriter(tmp_path / "bag") as bag:
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
        for k in range(40):
            pc = m.PoseStamped()
            pc.header.stamp.sec = 2 ** 31 - 1 if k % 2 else 0
            pc.header.stamp.nanosec = k * 1000
            pc.header.frame_id = "gripper_base"
            pc.pose.position.x = 1e-6 * k
            pc.pose.orientation.w = 1.0
            bag.write("/gripper/point_c", pc, T0 + k * DT)
            bag.write("/gripper/force_command", m.Float64MultiArray(data=[k % 3 * 0.01]),
                      T0 + k * DT + DT // 2)
    with pytest.raises(InputError, match=r"/gripper/point_c: the header stamps make a time "
                                         r"line of .* s over 0.039 s of recording .*went "
                                         r"back \d+ time\(s\).*the stamps are corrupt"):
        load_recording(tmp_path / "bag")
    assert analyze(tmp_path / "bag").timing["clock_restarts"] > 4    # the analysis goes on


def test_non_finite_point_c_is_counted_and_left_out_of_the_figures(closed_loop, tmp_path):
    """Point C NaN in every 7th sample and inf in one: the analysis says how many and
    leaves them out (no nan % or inf % among the figures); identification notes them too."""
    bag, _ = closed_loop

    def spoiled(topic, msg, k):
        if topic == "/gripper/point_c" and (k % 7 == 3 or k == 30):
            msg.pose.position.x = float("inf") if k == 30 else float("nan")
        return msg

    bad = rewritten(bag, tmp_path / "bad", spoiled)
    a = analyze(bad)
    n = a.timing["point_c_samples"]
    bads = sum(1 for k in range(n) if k % 7 == 3 or k == 30)
    assert f"{bads} of {n} point-C sample(s) in /gripper/point_c with a non-finite C.x: " \
           "left out of the step metrics, the tracking error and the plots" in a.notes
    for row in a.steps:
        for key in ("overshoot", "steady_state_error", "rise_time", "settling_time"):
            assert row[key] is None or np.isfinite(row[key]), (key, row)
    assert np.isfinite(a.tracking["rms_error"]) and np.isfinite(a.tracking["max_error"])
    y = a.series["y"]
    assert all(np.all(np.isfinite(y[k])) for k in ("min", "max", "mean"))
    clean = analyze(bag)
    assert not any("non-finite" in note for note in clean.notes)
    assert a.tracking["samples"] == clean.tracking["samples"] - sum(
        1 for k in range(n) if (k % 7 == 3 or k == 30) and k > 10)  # after the first setpoint
    data = load_recording(bad, point_topic="/gripper/point_c")
    assert f"{bads} point-C sample(s) of /gripper/point_c with a non-finite C.x left out " \
           "(gaps on the grid)" in data.provenance["notes"]
