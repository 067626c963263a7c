"""Node logic and the standalone runner, without ROS: the same code the rclpy nodes run."""

import math

import numpy as np
import pytest

from flexgripper import msgs
from flexgripper.errors import InputError
from flexgripper.mechanism import load_model, static_response
from flexgripper.nodes.bus import Bus, resolve
from flexgripper.nodes.device import DeviceNode, joint_names
from flexgripper.nodes.params import SIM_PARAMS, load_param_file, validate
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone, sim_parameters


@pytest.fixture(scope="module")
def model():
    return load_model(config_path("gripper.yaml"))


def device(model, **over):
    """The exact device (its force driver ideal: commands held as they come)."""
    logs = []
    params = validate({"actuators": "ideal", **over}, SIM_PARAMS)
    node = DeviceNode(model, params, msgs, log=lambda lvl, txt: logs.append((lvl, txt)))
    return node, logs


def cmd(*values):
    m = msgs.Float64MultiArray()
    m.data = [float(v) for v in values]
    return m


def test_command_in_state_out(model):
    node, _ = device(model)
    node.on_timer(0)
    node.on_force_command(cmd(0.05), 0)
    for k in range(1, 2001):                     # 2 s at 1 kHz: settled
        out = dict(node.on_timer(k * 1_000_000))
    js, pc = out["joint_states"], out["point_c"]
    assert list(js.name) == joint_names(model) == [f"{h.name}_{a}" for h in model.hinges
                                                   for a in ("x", "y", "theta")] + ["piezo"]
    assert js.header.frame_id == pc.header.frame_id == "gripper_base"
    assert msgs.to_ns(pc.header.stamp) == 2_000_000_000
    st = static_response(model, [0.05])
    rest = next(o.point for o in model.spec.outputs if o.name == "C")
    assert pc.pose.position.x - rest[0] == pytest.approx(st.outputs["C"][0], rel=1e-7)
    assert 2 * math.atan2(pc.pose.orientation.z, pc.pose.orientation.w) == pytest.approx(
        st.outputs["C"][2], rel=1e-7)
    i = list(js.name).index("pivot_r_theta")
    assert js.position[i] == pytest.approx(st.hinge_deflection["pivot_r"][2], rel=1e-7)
    assert js.effort[i] == pytest.approx(st.hinge_load["pivot_r"][2], rel=1e-6)
    assert abs(js.velocity[i]) < 1e-9
    # the actuator joint: its point along its direction, B_u^T K^-1 B_u f, and the force
    a = list(js.name).index("piezo")
    B = model.input_matrix
    x_act = float(B[:, 0] @ np.linalg.solve(model.K, B[:, 0] * 0.05))
    assert x_act > 0 and js.position[a] == pytest.approx(x_act, rel=1e-7)
    assert js.effort[a] == 0.05 and abs(js.velocity[a]) < 1e-9


def test_published_values_are_stored_as_rclpy_stores_them(model):
    """The device and the controller store their values without the per-field check:
    they must be of the exact types rclpy keeps (float, int, array('d')), which the check
    of the same message by msgs.to_dict / a fresh checked copy confirms, and the samples
    are new objects each time (a subscriber may keep them)."""
    from array import array
    from flexgripper.standalone import controller_parameters

    s = Standalone(params=sim_parameters(), controller=controller_parameters())
    seen = []
    s.bus.listen(lambda topic, m, now: seen.append((topic, m)))
    s.setpoint_at(0.001, 2e-5)
    s.run(0.005)
    state = [m for t, m in seen if t.endswith(("joint_states", "point_c", "force_command"))]
    assert len({id(m) for m in state}) == len(state) >= 15
    for m in state:
        assert msgs.to_dict(msgs.from_dict(type(m), msgs.to_dict(m))) == msgs.to_dict(m)
        if isinstance(m, msgs.PoseStamped):
            p, q = m.pose.position, m.pose.orientation
            assert {type(v) for v in (p.x, p.y, p.z, q.x, q.y, q.z, q.w)} == {float}
            assert {type(m.header.stamp.sec), type(m.header.stamp.nanosec)} == {int}
        else:
            seqs = (m.position, m.velocity, m.effort) if isinstance(m, msgs.JointState) \
                else (m.data,)
            assert all(type(v) is array and v.typecode == "d" for v in seqs)


def test_command_takes_effect_when_it_arrives(model):
    """A command between ticks is applied from its arrival, exactly."""
    a, _ = device(model)
    b, _ = device(model)
    for n in (a, b):
        n.on_timer(0)
    a.on_force_command(cmd(0.05), 300_000)      # at 0.3 ms
    a.on_timer(1_000_000)
    b.sim.step(3e-4)
    b.sim.set_force([0.05])
    b.sim.step(7e-4)
    np.testing.assert_allclose(a.sim.z, b.sim.z, rtol=1e-12, atol=0)


def test_bad_commands_are_refused_logged_once_per_burst_and_counted(model):
    node, logs = device(model)
    node.on_timer(0)
    node.on_force_command(cmd(0.1), 0)
    for bad in (cmd(float("nan")), cmd(0.1, 0.2), cmd(), cmd(float("inf"))):
        node.on_force_command(bad)
    assert node.refused == 4
    assert node.sim.command.tolist() == [0.1]
    assert len([l for l in logs if "refused" in l[1]]) == 1     # one line for the burst
    node.on_force_command(cmd(0.2))
    assert any("after 4 malformed force commands" in t for _, t in logs)
    node.on_force_command(cmd(float("nan")))
    assert len([l for l in logs if "refused" in l[1]]) == 2     # a new burst, a new line
    (_, diag), = node.diagnostics(10)
    act = next(s for s in diag.status if s.name.endswith("actuator"))
    values = {kv.key: kv.value for kv in act.values}
    assert float(values["refused_commands"]) == 5
    assert act.level == msgs.DiagnosticStatus.WARN


def test_saturation_and_yield_in_diagnostics(model):
    node, _ = device(model)
    node.on_timer(0)
    node.on_force_command(cmd(0.9), 0)           # above the 0.5 N limit and the yield force
    for k in range(1, 30):
        node.on_timer(k * 1_000_000)
    (_, diag), = node.diagnostics(30_000_000)
    by = {s.name.split(": ")[1]: s for s in diag.status}
    assert by["stress"].level == msgs.DiagnosticStatus.ERROR
    assert "yield" in by["stress"].message
    assert {kv.key: kv.value for kv in by["actuator"].values}["piezo_saturated"] == "true"
    ok, text = node.on_reset()
    assert ok and "reset" in text
    assert not node.sim.yielded and node.sim.time == 0.0


def test_real_time_factor_after_a_reset(model):
    """The factor is simulated over wall time since the last report; a reset restarts it."""
    wall = [0.0]
    params = validate({}, SIM_PARAMS)
    node = DeviceNode(model, params, msgs, log=lambda *a: None, wall_clock=lambda: wall[0])
    node.on_timer(0)
    for k in range(1, 11):                       # 10 ms simulated in 5 ms of wall time
        wall[0] += 0.5e-3
        node.on_timer(k * 1_000_000)
    node.on_reset()
    for k in range(11, 21):
        wall[0] += 0.5e-3
        node.on_timer(k * 1_000_000)
    (_, diag), = node.diagnostics(20_000_000)
    timing = next(s for s in diag.status if s.name.endswith("timing"))
    rtf = float({kv.key: kv.value for kv in timing.values}["real_time_factor"])
    assert rtf == pytest.approx(2.0, rel=0.15)


def test_overruns_are_counted(model):
    node, _ = device(model)
    node.on_timer(0)
    node.on_timer(1_000_000)
    node.on_timer(4_000_000)                     # a 3 ms gap at 1 kHz
    assert node.overruns == 1
    (_, diag), = node.diagnostics(4_000_000)
    timing = next(s for s in diag.status if s.name.endswith("timing"))
    assert float({kv.key: kv.value for kv in timing.values}["max_period"]) == pytest.approx(3e-3)


def test_simulated_clock_mode_publishes_clock(model):
    params = validate({"real_time_factor": 10.0}, SIM_PARAMS)
    node = DeviceNode(model, params, msgs, clock_mode="simulated")
    node.on_timer(0)
    out = dict(node.on_timer(1_000_000))         # 1 ms of wall clock = 10 ms simulated
    assert msgs.to_ns(out["/clock"].clock) == 10_000_000
    assert msgs.to_ns(out["point_c"].header.stamp) == 10_000_000


@pytest.mark.parametrize("size", [4, 8])
def test_marker_placeholders_are_found_at_any_alignment_once(size):
    """The template's placeholder search: each pattern's one offset, whatever its byte
    alignment (as bytes.find gives it), and a pattern found twice is refused."""
    from flexgripper.nodes.markers import _offsets

    rng = np.random.default_rng(size)
    data = bytearray(rng.integers(0, 256, 997, dtype=np.uint8).tobytes())
    at = rng.choice(np.arange(0, 997 - 2 * size, size + 1), 40, replace=False)
    pats = [bytes([7, k, 11, 13, 17, 19, 23, 29][:size]) for k in range(40)]
    for a, pat in zip(at, pats):
        data[a:a + size] = pat
    found = _offsets(bytes(data), pats)
    assert found.tolist() == [bytes(data).find(p) for p in pats] == at.tolist()
    data[-size:] = pats[5]                             # a second copy
    with pytest.raises(AssertionError, match="not unique"):
        _offsets(bytes(data), pats)


def test_markers_are_the_drawing_of_the_deformed_mechanism(model):
    """The CDR bytes of the markers, decoded by rosbags (an independent decoder), hold the
    outlines ``flexgripper draw`` computes for the same deformation, and the stamp."""
    from rosbags.typesys import Stores, get_typestore

    from flexgripper.mechanism.draw import deformed_points

    node, _ = device(model)
    node.on_timer(0)
    node.on_force_command(cmd(0.1), 0)
    node.on_timer(3_000_000)                      # moving: rigid bodies and bent hinges
    (topic, data), = node.markers(3_000_000)
    assert topic == "markers" and isinstance(data, bytes)
    ts = get_typestore(Stores.ROS2_JAZZY)
    arr = ts.deserialize_cdr(data, "visualization_msgs/msg/MarkerArray")
    assert all(m.header.frame_id == "gripper_base" and m.header.stamp.sec == 0
               and m.header.stamp.nanosec == 3_000_000 for m in arr.markers)
    kinds = [m.ns for m in arr.markers]
    assert kinds.count("bodies") == len(model.spec.bodies)
    assert kinds.count("hinges") == len(model.hinges) and kinds[-1] == "point_c"
    scale = node.params["marker_exaggeration"]
    u = node.sim.state()[:model.ndof]
    bodies, hinges = deformed_points(model, u, scale, hinge_points=24)
    for m, ref in zip(arr.markers, list(bodies.values()) + list(hinges.values())):
        assert m.type == msgs.Marker.LINE_STRIP
        pts = np.array([(p.x, p.y) for p in m.points])
        np.testing.assert_allclose(pts, np.vstack([ref, ref[:1]]), rtol=0, atol=1e-15)
    sph = arr.markers[-1]
    rest = next(o.point for o in model.spec.outputs if o.name == "C")
    d = node.sim.outputs().points["C"] * scale
    assert sph.pose.position.x == pytest.approx(rest[0] + d[0], abs=1e-15)
    assert msgs.from_cdr(msgs.MarkerArray, data).markers[1].points[2].x == \
        arr.markers[1].points[2].x
    moved = np.array([(p.x, p.y) for p in arr.markers[1].points])
    (_, again), = node.markers(3_000_000)
    assert again == data                          # the same state: the same bytes
    node.on_reset()
    (_, rest_bytes), = node.markers(0)
    at_rest = ts.deserialize_cdr(rest_bytes, "visualization_msgs/msg/MarkerArray")
    assert not np.allclose(np.array([(p.x, p.y) for p in at_rest.markers[1].points]), moved)


def test_parameters_are_validated():
    with pytest.raises(InputError, match="publish_rate: must be in"):
        validate({"publish_rate": 0.0}, SIM_PARAMS)
    with pytest.raises(InputError, match="publish_rate: must be float"):
        validate({"publish_rate": "fast"}, SIM_PARAMS)
    with pytest.raises(InputError, match="wobble: is not a parameter"):
        validate({"wobble": 1.0}, SIM_PARAMS)
    assert validate({"publish_rate": 500}, SIM_PARAMS)["publish_rate"] == 500.0
    p = load_param_file(config_path("sim.yaml"), "gripper_sim")
    assert p["publish_rate"] == 1000.0


def test_bad_parameter_file(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("/**/gripper_sim:\n  ros__parameters:\n    publish_rate: -5.0\n")
    with pytest.raises(InputError, match="p.yaml: publish_rate: must be in"):
        sim_parameters(f)
    f.write_text("gripper_sim: [1, 2\n")
    with pytest.raises(InputError, match="not valid YAML"):
        sim_parameters(f)


def test_bus_semantics():
    bus = Bus()
    seen = []
    bus.subscribe("/a", lambda m: (seen.append(("a", m, bus.now_ns)), bus.publish("/b", m + 1)))
    bus.subscribe("/b", lambda m: seen.append(("b", m, bus.now_ns)))
    bus.timer(10, lambda now: bus.publish("/a", now))
    bus.at(15, lambda now: seen.append(("at", now, bus.now_ns)))
    bus.run_until(20)
    assert seen == [("a", 0, 0), ("b", 1, 0), ("a", 10, 10), ("b", 11, 10), ("at", 15, 15),
                    ("a", 20, 20), ("b", 21, 20)]
    assert resolve("gripper", "gripper_sim", "~/reset") == "/gripper/gripper_sim/reset"
    assert resolve("gripper", "n", "point_c") == "/gripper/point_c"
    assert resolve("gripper", "n", "/clock") == "/clock"
    with pytest.raises(InputError, match="nobody serves"):
        bus.call("/nothing")


def test_standalone_run_is_recorded_and_read_by_rosbags(tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    bag = tmp_path / "step"
    with Standalone(record=bag) as s:
        s.command_at(0.0, [0.0])
        s.command_at(0.002, [0.05])
        log = s.run(0.05)
    assert s.bus.call("/gripper/gripper_sim/reset")[0]      # (its report is not recorded)
    assert len(log.t) == 51
    y_end = log.y[-1]
    s.run(0.06)                                # after close: the bag is not written to
    counts, last_x = {}, None
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types["/gripper/point_c"] == "geometry_msgs/msg/PoseStamped"
        assert types["/gripper/joint_states"] == "sensor_msgs/msg/JointState"
        assert types["/gripper/force_command"] == "std_msgs/msg/Float64MultiArray"
        for conn, t, raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == "/gripper/point_c":
                m = reader.deserialize(raw, conn.msgtype)
                last_x = m.pose.position.x
                assert t == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
            if conn.topic == "/gripper/force_command":
                m = reader.deserialize(raw, conn.msgtype)
                assert list(m.data) in ([0.0], [0.05])
    assert counts["/gripper/point_c"] == 51 and counts["/gripper/joint_states"] == 51
    assert counts["/gripper/force_command"] == 2
    rest = next(o.point for o in s.model.spec.outputs if o.name == "C")
    assert last_x - rest[0] == pytest.approx(y_end, rel=1e-12)


def test_the_bag_holds_the_run_configuration(tmp_path):
    from flexgripper.recording import BagReader
    bag = tmp_path / "cfg"
    with Standalone(record=bag) as s:
        s.run(0.005)
    meta = BagReader(bag).run_metadata()
    assert meta["mechanism"] == config_path("gripper.yaml").read_text()
    assert '"publish_rate": 1000.0' in meta["parameters"]
    assert meta["package_version"]


def test_standalone_is_deterministic():
    runs = []
    for _ in range(2):
        s = Standalone()
        s.command_at(0.0, [0.03])
        runs.append(s.run(0.02).y)
    assert runs[0] == runs[1]


def test_fixed_steps_make_an_exact_sampled_loop_whatever_the_timer_does(model):
    """step_mode fixed: one period per tick however late it comes, and a command acts from
    the tick before it arrived -- what the same loop gives on exact ticks."""
    params = validate({"step_mode": "fixed", "actuators": "ideal"}, SIM_PARAMS)
    late = DeviceNode(model, params, msgs, log=lambda *a: None, clock_mode="simulated")
    exact, _ = device(model)
    rng = np.random.default_rng(4)
    wall = 0
    for k in range(40):
        wall += int(rng.uniform(0.4e6, 3e6))             # a timer 0.4 .. 3 ms late or early
        a = dict(late.on_timer(wall))["point_c"]
        b = dict(exact.on_timer(k * 1_000_000))["point_c"]
        assert msgs.to_ns(a.header.stamp) == k * 1_000_000            # simulated time
        assert a.pose.position.x == pytest.approx(b.pose.position.x, abs=1e-15)
        f = cmd(0.02 + 0.01 * math.sin(k))                # the reply to this sample
        late.on_force_command(f, wall + int(0.3e6))
        exact.on_force_command(f, k * 1_000_000)
    assert late.sim.time == pytest.approx(exact.sim.time, abs=1e-12)


def test_point_c_pose_reads_back_the_controlled_axis():
    """The one reading of point_c: the device's pose of a displacement (dx, dy, theta) from
    rest gives each axis back, theta through the quaternion, for every mechanism axis."""
    import math

    from flexgripper import msgs
    from flexgripper.mechanism import load_model
    from flexgripper.nodes.pose import ControlledAxis, pose_axis, rest_point
    from flexgripper.paths import config_path

    spec = load_model(config_path("gripper.yaml")).spec
    rest = rest_point(spec, "C")
    m = msgs.PoseStamped()
    dx, dy, th = 3e-6, -2e-6, 0.3
    m.pose.position.x, m.pose.position.y = rest[0] + dx, rest[1] + dy
    m.pose.orientation.z, m.pose.orientation.w = math.sin(th / 2), math.cos(th / 2)
    for axis, d in enumerate((dx, dy, th)):
        c = ControlledAxis("C", axis, 0.0 if axis == 2 else float(rest[axis]))
        assert c.displacement(m.pose) == pytest.approx(d, rel=1e-9, abs=1e-18)
    assert ControlledAxis.of(spec).displacement(m.pose) == pytest.approx(dx, rel=1e-9)
    assert pose_axis(m.pose, 2) == pytest.approx(th, rel=1e-12)
    with pytest.raises(KeyError, match="no output point 'Z'"):
        rest_point(spec, "Z")


def test_diagnostics_read_back_exactly():
    """The device's diagnostics, written and read through nodes/diag: every number reads
    back to the float the device holds (its peak stress, its simulated time), counters as
    whole numbers, and the parts found by name."""
    from flexgripper.nodes import diag

    s = Standalone()
    s.command_at(0.001, [0.037])
    s.run(0.02)
    (_, msg), = s.device.diagnostics(s.bus.now_ns)
    parts = {diag.part(name): (kv, level) for name, kv, level in diag.read(msg)}
    assert set(parts) == {diag.STRESS, diag.ACTUATOR, diag.TIMING, diag.SENSORS}
    stress, timing = parts[diag.STRESS][0], parts[diag.TIMING][0]
    sensors = parts[diag.SENSORS][0]
    chain = s.device.measured.instruments.displacement
    assert diag.number(sensors, "displacement" + diag.RESOLUTION) == chain.resolution[0] > 0
    assert sensors["displacement" + diag.OUT_OF_RANGE] == "0"
    assert diag.number(stress, diag.PEAK_SINCE_RESET) == s.device.sim.peak_stress_ratio > 0
    assert diag.number(timing, diag.SIMULATED_TIME) == s.device.sim.time
    assert stress[diag.YIELDED] == "false" and timing[diag.OVERRUNS] == "0"
    assert s.log.stress[-1] == s.device.sim.peak_stress_ratio       # the runner's reading
    assert math.isnan(diag.number(stress, "no such key"))


def test_listeners_for_some_topics_keep_the_order_of_all_listeners_and_subscribers():
    bus, seen = Bus(), []
    bus.listen(lambda t, m, now: seen.append(("all", t, m)))
    bus.listen(lambda t, m, now: seen.append(("a only", t, m)), topics=["/a"])
    bus.subscribe("/a", lambda m: seen.append(("sub a", m)))
    bus.listen(lambda t, m, now: seen.append(("all 2", t, m)))
    bus.publish("/a", 1)
    bus.publish("/b", 2)
    assert seen == [("all", "/a", 1), ("a only", "/a", 1), ("all 2", "/a", 1), ("sub a", 1),
                    ("all", "/b", 2), ("all 2", "/b", 2)]
    bus.subscribe("/b", lambda m: seen.append(("sub b", m)))     # the wiring changes later
    bus.publish("/b", 3)
    assert seen[-3:] == [("all", "/b", 3), ("all 2", "/b", 3), ("sub b", 3)]


def test_samples_made_slot_by_slot_equal_those_made_by_the_constructors(model):
    d, _ = device(model)
    d.on_force_command(cmd(0.03), 0)
    d.on_timer(2_000_000)
    fast = d.state_messages(3_000_000_123)
    d._plain = False                       # the constructors' path, as under rclpy
    slow = d.state_messages(3_000_000_123)
    assert fast == slow
    for a, b in zip(fast, slow):
        assert msgs.to_cdr(a) == msgs.to_cdr(b)
        assert a.header is not b.header and a.header.stamp is not b.header.stamp
    assert fast[1].pose.position is not slow[1].pose.position


def test_publish_all_inside_and_outside_a_callback_keeps_publish_order():
    bus, seen = Bus(), []
    node = bus.node("n", "ns")
    bus.listen(lambda t, m, now: seen.append((t, m)))
    node.subscribe("a", lambda m: node.publish_all([("c", m + 10), ("d", m + 20)]))
    node.publish_all([("a", 1), ("b", 2)])           # outside: a's replies come before b
    assert seen == [("/ns/a", 1), ("/ns/c", 11), ("/ns/d", 21), ("/ns/b", 2)]
    seen.clear()
    bus.timer(10, lambda now: node.publish_all([("a", 3), ("b", 4)]))
    bus.run_until(0)                                  # inside: queued after b, in order
    assert seen == [("/ns/a", 3), ("/ns/b", 4), ("/ns/c", 13), ("/ns/d", 23)]
    assert bus.published == {"/ns/a": 2, "/ns/b": 2, "/ns/c": 2, "/ns/d": 2}


def _fired(batched: bool, add_timer_at=None, fail_at=None):
    """The callbacks of a 1 ms timer (batched or not) among others, in order."""
    bus, seen = Bus(), []

    def tick(now):
        seen.append(("tick", now))
        if now == add_timer_at:            # a tick that adds a timer due in its stretch
            bus.at(now + 1_500_000, lambda t: seen.append(("added", t)))
        if now == fail_at:
            raise RuntimeError("tick failed")

    def batch(first, period, count):
        seen.append(("batch", count))
        now = first
        for _ in range(count):
            bus.now_ns = now
            tick(now)
            if add_timer_at == now:
                return
            now += period

    bus.timer(4_000_000, lambda now: seen.append(("made first", now)), start_ns=2_000_000)
    bus.timer(1_000_000, tick, batch=batch if batched else None)
    bus.timer(7_000_000, lambda now: seen.append(("other", now)), start_ns=3_000_000)
    bus.at(5_000_000, lambda now: seen.append(("once", now)))
    bus.timer(1_000_000, lambda now: seen.append(("same instant", now)), start_ns=9_000_000)
    try:
        bus.run_until(12_000_000)
    except RuntimeError:
        bus.run_until(12_000_000)          # the run goes on after the tick that failed
    return [s for s in seen if s[0] != "batch"], [s[1] for s in seen if s[0] == "batch"]


@pytest.mark.parametrize("case", [{}, {"add_timer_at": 6_000_000}, {"fail_at": 4_000_000}])
def test_a_batched_timer_fires_as_one_by_one(case):
    """A timer's batch callback gets its firings before any other timer's (the instant of
    another's left to the heap's order of creation), and the bus goes on after the last
    that fired: after a tick that added a timer, or one that raised."""
    one, _ = _fired(False, **case)
    got, counts = _fired(True, **case)
    assert got == one and counts and min(counts) >= 2
    assert [s for s in one if s[0] == "tick"] == [("tick", k * 1_000_000) for k in range(13)]
    assert ("added", 7_500_000) in one if case.get("add_timer_at") else True


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_axis_read_off_a_samples_values_is_the_poses_to_the_bit(axis):
    """sample_axis (the in-process run's feedback, no pose made) against axis_value of the
    pose point_pose makes of the same values, on every axis."""
    from flexgripper.nodes.pose import axis_value, sample_axis
    from flexgripper.nodes.samples import point_pose

    rng = np.random.default_rng(axis)
    rest, nj = (0.0123, -0.0045), 7
    for _ in range(500):
        values = (rng.normal(size=3 * nj + 3) * 10.0 ** rng.integers(-9, 0)).tolist()
        assert sample_axis(rest, values, nj, axis) == \
            axis_value(*point_pose(rest, values, nj), axis)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_the_axis_of_a_reading_is_the_measured_poses_to_the_bit(axis):
    """reading_axis (the in-process run's measured feedback) against axis_value of the pose
    Measurements.pose makes of the same reading, on every axis, zeros of both signs too."""
    from flexgripper.nodes.measured import Measurements
    from flexgripper.nodes.pose import axis_value, reading_axis

    meas = Measurements.__new__(Measurements)
    meas.rest_xy, meas.axis = (0.0123, -0.0045), axis
    rng = np.random.default_rng(10 + axis)
    for d in [0.0, -0.0] + (rng.normal(size=500) * 10.0 ** rng.integers(-9, 0, 500)).tolist():
        got, want = reading_axis(meas.rest_xy, d, axis), axis_value(*meas.pose(d), axis)
        assert got == want and math.copysign(1, got) == math.copysign(1, want)
