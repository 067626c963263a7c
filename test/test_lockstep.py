"""Lockstep and stamped commands, without ROS: the node logic the rclpy sim node runs.

The device in lockstep publishes sample k stamped k periods and steps to k+1 only with the
command that answers k; what a client gets must equal the exact zero-order-hold
simulation of the same forces, on the ROS path (``lockstep_poll``) as on the bus.
"""

import numpy as np
import pytest

from flexgripper import msgs
from flexgripper.errors import InputError
from flexgripper.mechanism import load_model
from flexgripper.nodes.device import DeviceNode
from flexgripper.nodes.params import CONTROLLER_PARAMS, SIM_PARAMS, validate
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone

MS = 1_000_000


@pytest.fixture(scope="module")
def model():
    return load_model(config_path("gripper.yaml"))


class Wall:
    """A wall clock the test moves."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def lockstep_device(model, **over):
    wall, logs = Wall(), []
    node = DeviceNode(model, validate({"step_mode": "lockstep", "actuators": "ideal", **over},
                                      SIM_PARAMS), msgs,
                      log=lambda lvl, txt: logs.append((lvl, txt)), clock_mode="simulated",
                      wall_clock=wall)
    return node, wall, logs


def joint_command(stamp_ns, forces, names=("piezo",)):
    m = msgs.JointState()
    msgs.time_from_ns(stamp_ns, out=m.header.stamp)
    m.name, m.effort = list(names), [float(f) for f in forces]
    return m


def force_command(*forces):
    m = msgs.Float64MultiArray()
    m.data = [float(f) for f in forces]
    return m


def sample(out):
    d = dict(out)
    return msgs.to_ns(d["point_c"].header.stamp), d["point_c"].pose.position.x, d


def reference(node, forces):
    """Point C's x at samples 0..N of the exact ZOH batch run (an independent path:
    scipy lfilter per mode, not the per-step transition)."""
    tr = node.engine.new().run(np.asarray(forces)[:, None], node.period, record="all")
    i = node.engine.output_rows(("pos", "C"))[0]
    rest = node.rest["C"][0]
    return rest + tr.outputs[i]


def test_stamped_commands_step_exactly_one_period_each(model):
    node, wall, _ = lockstep_device(model)
    stamp, x0, first = sample(node.lockstep_poll())
    assert stamp == 0 and "/clock" in first
    assert node.lockstep_poll() == []              # nothing answered: it waits
    forces = np.random.default_rng(7).uniform(0.0, 0.06, 300)
    xs, stamps = [x0], [stamp]
    for k, f in enumerate(forces):
        node.on_joint_command(joint_command(k * MS, [f]))
        stamp, x, d = sample(node.lockstep_poll())
        assert msgs.to_ns(d["/clock"].clock) == stamp
        xs.append(x)
        stamps.append(stamp)
        wall.t += 1e-4                               # fast replies: never a timeout
    assert stamps == [k * MS for k in range(301)]  # exactly one period apart
    ref = reference(node, forces)
    err = np.max(np.abs(np.array(xs) - ref)) / np.max(np.abs(ref - node.rest["C"][0]))
    assert err < 1e-9
    assert node.gate.late == 0 and node.gate.stale == 0 and node.refused == 0
    # the actuator joint carries the force applied over the last step
    js = d["joint_states"]
    assert js.effort[list(js.name).index("piezo")] == pytest.approx(forces[-1])


def test_any_force_command_after_a_sample_answers_it(model):
    a, _, _ = lockstep_device(model)
    b, _, _ = lockstep_device(model)
    a.lockstep_poll()
    b.lockstep_poll()
    for k, f in enumerate([0.02, 0.05, 0.01, 0.0, 0.04]):
        a.on_force_command(force_command(f))
        b.on_joint_command(joint_command(k * MS, [f]))
        sa, xa, _ = sample(a.lockstep_poll())
        sb, xb, _ = sample(b.lockstep_poll())
        assert sa == sb == (k + 1) * MS and xa == xb


def test_a_second_command_for_an_answered_sample_waits_for_the_next(model):
    node, _, _ = lockstep_device(model)
    node.lockstep_poll()
    node.on_force_command(force_command(0.05))
    node.on_force_command(force_command(0.01))     # before the step: the newest holds
    sample(node.lockstep_poll())
    assert node.sim.command.tolist() == [0.01]
    assert node.lockstep_poll() == []              # sample 1 is not answered yet


def test_timeout_steps_with_the_held_command_and_counts_late_ones(model):
    node, wall, logs = lockstep_device(model, lockstep_timeout=0.5)
    node.lockstep_poll()
    wall.t = 0.6                                     # nobody commands yet: idle, not late
    stamp, _, _ = sample(node.lockstep_poll())
    assert stamp == MS and node.gate.late == 0
    node.on_joint_command(joint_command(MS, [0.03]))
    sample(node.lockstep_poll())
    wall.t = 0.9                                     # 0.3 s: still waiting
    assert node.lockstep_poll() == []
    wall.t = 1.2
    stamp, _, d = sample(node.lockstep_poll())       # timed out: held 0.03 N, one late
    assert stamp == 3 * MS and node.gate.late == 1
    assert node.sim.command.tolist() == [0.03]
    assert any("lockstep" in t and "held command" in t for _, t in logs)
    diag = dict(node.diagnostics(0))["diagnostics"]
    timing = next(s for s in diag.status if s.name.endswith("timing"))
    values = {kv.key: kv.value for kv in timing.values}
    assert values["late_commands"] == "1" and values["step_mode"] == "lockstep"
    assert "1 late" in timing.message


def test_stale_and_early_stamps(model):
    node, _, logs = lockstep_device(model)
    node.lockstep_poll()
    node.on_joint_command(joint_command(0, [0.02]))
    sample(node.lockstep_poll())                     # sample 1 out
    node.on_joint_command(joint_command(0, [0.04]))  # answers sample 0 again: stale
    assert node.gate.stale == 1 and node.lockstep_poll() == []
    assert node.sim.command.tolist() == [0.04]      # but the newest force holds
    node.on_joint_command(joint_command(5 * MS, [0.01]))   # a sample not yet published
    assert node.refused == 1 and node.sim.command.tolist() == [0.04]
    assert any("after the newest sample" in t for _, t in logs)


def test_a_reset_keeps_the_clock_running(model):
    """~/reset returns the device to rest, not its clock to 0: the first sample after it is
    one period after the newest before it (/clock never runs back; a bag holds one
    timeline), the environment's clock (the floor's, the drift's) agrees with it, a command
    in flight for the sample before the reset is stale (not refused as ahead of the
    newest), and the samples after it are the exact response from rest."""
    node, wall, logs = lockstep_device(model)
    node.lockstep_poll()
    for k in range(20):
        node.on_joint_command(joint_command(k * MS, [0.05]))
        stamp, _, _ = sample(node.lockstep_poll())
    assert stamp == 20 * MS
    ok, text = node.on_reset()
    assert ok and "after 0.020000 s of simulated time" in text and "on at 0.021000 s" in text
    stamp, x0, d = sample(node.lockstep_poll())
    assert stamp == msgs.to_ns(d["/clock"].clock) == 21 * MS
    assert node.added.clock == pytest.approx(0.021, abs=1e-15) and node.sim.time == 0.0
    node.on_joint_command(joint_command(20 * MS, [0.05]))     # in flight across the reset
    assert node.gate.stale == 1 and node.refused == 0 and node.lockstep_poll() == []
    assert not any("after the newest sample" in t for _, t in logs)
    forces = np.random.default_rng(3).uniform(0.0, 0.06, 50)
    xs, stamps = [x0], [stamp]
    for k, f in enumerate(forces):
        node.on_joint_command(joint_command((21 + k) * MS, [f]))
        stamp, x, _ = sample(node.lockstep_poll())
        xs.append(x)
        stamps.append(stamp)
    assert stamps == [(21 + k) * MS for k in range(51)]
    diag = dict(node.diagnostics(0))["diagnostics"]
    stress = {kv.key: kv.value for s in diag.status if s.name.endswith("stress")
              for kv in s.values}
    assert stress["resets"] == "1" and float(stress["last_reset"]) == 0.02   # its newest
    ref = reference(node, forces)
    assert np.max(np.abs(np.array(xs) - ref)) < 1e-9 * np.max(np.abs(ref - node.rest["C"][0]))


def test_a_reset_keeps_a_fixed_steps_clock_running(model):
    """In fixed steps on the device's own clock (/clock) a reset does not rewind the stamps
    either: the sample after it is one period after the newest."""
    node = DeviceNode(model, validate({"step_mode": "fixed", "actuators": "ideal"},
                                      SIM_PARAMS), msgs, clock_mode="simulated")
    stamps = [sample(node.on_timer(k * MS))[0] for k in range(10)]
    node.on_reset()
    stamps += [sample(node.on_timer(k * MS))[0] for k in range(10, 15)]
    assert stamps == [k * MS for k in range(15)]


def test_a_reset_faster_than_real_time_keeps_the_samples_gap(model):
    """At real_time_factor 10 (elapsed, its own clock) the samples are 10 ms of simulated
    time apart, and so is the first after a reset from the newest before it."""
    node = DeviceNode(model, validate({"step_mode": "elapsed", "real_time_factor": 10.0,
                                       "actuators": "ideal"}, SIM_PARAMS), msgs,
                      clock_mode="simulated")
    stamps = [sample(node.on_timer(k * MS))[0] for k in range(5)]
    node.on_reset()
    stamps += [sample(node.on_timer(k * MS))[0] for k in range(5, 8)]
    assert stamps == [10 * k * MS for k in range(8)]


@pytest.mark.parametrize("names, effort, why", [
    ([], [0.1], "no joint names"),
    (["piezo"], [0.1, 0.2], "1 name(s) but 2 effort"),
    (["piezo", "piezo"], [0.1, 0.2], "named twice"),
    (["pivot_r_x"], [0.1], "'pivot_r_x' is not an actuator"),
    (["piezo"], [float("nan")], "must be finite"),
])
def test_malformed_joint_commands_are_refused_with_the_reason(model, names, effort, why):
    node, _, logs = lockstep_device(model)
    node.lockstep_poll()
    node.on_joint_command(joint_command(0, [0.02]))
    node.lockstep_poll()
    node.on_joint_command(joint_command(MS, effort, names))
    assert node.refused == 1 and node.sim.command.tolist() == [0.02]
    assert node.lockstep_poll() == []               # a refused command answers nothing
    assert any(why in t for _, t in logs), logs


def test_runtime_rate_change_keeps_stamps_increasing(model):
    node, _, _ = lockstep_device(model)
    node.lockstep_poll()
    node.on_force_command(force_command(0.01))
    sample(node.lockstep_poll())
    node.reconfigure(validate({"step_mode": "lockstep", "publish_rate": 500.0}, SIM_PARAMS))
    node.on_force_command(force_command(0.01))
    stamp, _, _ = sample(node.lockstep_poll())
    assert stamp == 3 * MS                           # 1 ms, then a 2 ms period


def closed_loop(step_mode, command_topic, setpoints):
    from flexgripper.standalone import controller_parameters, sim_parameters

    run = Standalone(params=sim_parameters(overrides={"step_mode": step_mode}),
                     controller=controller_parameters(overrides={"command_topic":
                                                                 command_topic}))
    for t, r in setpoints:
        run.setpoint_at(t, r)
    log = run.run(0.06)
    return run, np.asarray(log.t), np.asarray(log.y)


def test_bus_lockstep_with_stamped_commands_equals_the_default_loop():
    sp = [(0.005, 20e-6), (0.03, 10e-6)]
    base, t0, y0 = closed_loop("elapsed", "force_command", sp)
    lock, t1, y1 = closed_loop("lockstep", "joint_command", sp)
    np.testing.assert_array_equal(t0, t1)
    assert np.max(np.abs(y1 - y0)) <= 1e-12 * np.max(np.abs(y0))
    assert lock.device.gate.late == 0 and lock.device.refused == 0
    # the controller answered each sample with its stamp: it adopted each setpoint at the
    # first sample after it
    assert [s for _, s in lock.controller.adopted] == [0.0, 20e-6, 10e-6]
    assert [t for t, _ in lock.controller.adopted][1:] == [6 * MS, 31 * MS]


def test_controller_stamps_joint_commands_with_the_sample_it_answers(model):
    from flexgripper.control.identification import load_identified
    from flexgripper.nodes.controller import ControllerNode

    plant = load_identified(config_path("identified_tf.yaml")).tf
    c = ControllerNode(model, plant, validate({"command_topic": "joint_command"},
                                              CONTROLLER_PARAMS), msgs)
    pc = msgs.PoseStamped()
    msgs.time_from_ns(1_234_000_000, out=pc.header.stamp)
    pc.pose.position.x = next(o.point for o in model.spec.outputs if o.name == "C")[0]
    (topic, cmd), = c.on_point_c(pc, 99)
    assert topic == "joint_command" and msgs.to_ns(cmd.header.stamp) == 1_234_000_000
    assert list(cmd.name) == ["piezo"] and len(cmd.effort) == 1


def test_yield_fraction_changed_at_run_time_is_enforced(model):
    from flexgripper.control.identification import load_identified
    from flexgripper.nodes.controller import ControllerNode

    plant = load_identified(config_path("identified_tf.yaml")).tf
    c = ControllerNode(model, plant, validate({}, CONTROLLER_PARAMS), msgs)
    sp = msgs.Float64()
    sp.data = 0.6 * 0.8 * c.f_yield * c.design.K_dc     # 60 % of the allowed force
    assert c.on_setpoint(sp)
    c.params["yield_fraction"] = 0.1
    assert not c.on_setpoint(sp) and c.refused == 1
    # the first setpoint (a parameter) is held to the same rule as those sent after
    over = 1.01 * 0.8 * c.f_yield * c.design.K_dc
    with pytest.raises(InputError, match=r"^initial_setpoint: .* beyond 0.8 of the yield"):
        ControllerNode(model, plant, validate({"initial_setpoint": over}, CONTROLLER_PARAMS),
                       msgs)


def test_a_recording_with_stamped_commands_is_analysed_and_knows_the_device(tmp_path):
    """The bag of a lockstep loop with joint_command: the analysis takes the force from it,
    and the device's description (parameters, mechanism) is in the run metadata."""
    import json

    from flexgripper.analysis.replay import analyze
    from flexgripper.recording import BagReader
    from flexgripper.standalone import controller_parameters, sim_parameters

    results = {}
    for mode, topic in (("elapsed", "force_command"), ("lockstep", "joint_command")):
        run = Standalone(params=sim_parameters(overrides={"step_mode": mode,
                                                          "max_frequency": 5000.0}),
                         controller=controller_parameters(overrides={"command_topic": topic}),
                         record=tmp_path / mode)
        run.setpoint_at(0.005, 20e-6)
        run.run(0.04)
        run.close()
        results[mode] = analyze(tmp_path / mode, resimulate=True)
    a, b = results["elapsed"], results["lockstep"]
    assert b.topics["force_command"] == "/gripper/joint_command"
    assert a.steps[0]["overshoot"] == pytest.approx(b.steps[0]["overshoot"], abs=1e-12)
    assert a.effort["actuators"][0]["peak"] == pytest.approx(b.effort["actuators"][0]["peak"])
    assert b.resimulation["max_difference_of_peak"] < 1e-12     # the same engine
    meta = BagReader(tmp_path / "lockstep").run_metadata()
    params = json.loads(meta["parameters"])
    assert params["step_mode"] == "lockstep" and params["max_frequency"] == 5000.0
    assert "reduced (modes <= 5000 Hz)" in b.resimulation["engine"]
    assert BagReader(tmp_path / "lockstep").summary().topics[
        "/gripper/device_description"].count == 1


def test_stamped_commands_are_placed_by_their_stamps_not_their_arrival(tmp_path):
    """A recorder that logs every command 1.7 periods late (a slow transport): the
    stamped commands still re-simulate exactly, because each names its sample; the same
    forces unstamped, placed by arrival, do not."""
    from flexgripper.analysis.replay import analyze
    from flexgripper.recording import BagWriter
    from flexgripper.standalone import controller_parameters, sim_parameters

    run = Standalone(params=sim_parameters(overrides={"step_mode": "lockstep",
                                                      "actuators": "ideal"}),
                     controller=controller_parameters(overrides={"command_topic":
                                                                 "joint_command"}))
    seen = []
    run.bus.listen(lambda topic, msg, now: seen.append((topic, msg, now)))
    run.setpoint_at(0.005, 20e-6)
    run.run(0.03)
    meta = {"mechanism": run.model.spec.source_text,
            "parameters": '{"full_model": false, "max_frequency": 20000.0}'}
    late = int(1.7 * MS)
    for name, stamped in (("stamped", True), ("unstamped", False)):
        with BagWriter(tmp_path / name, metadata=meta) as bag:
            bag.add_topic("/gripper/point_c", msgs.PoseStamped, "sensor_data")
            bag.add_topic("/gripper/joint_command" if stamped else "/gripper/force_command",
                          msgs.JointState if stamped else msgs.Float64MultiArray)
            for topic, msg, now in seen:
                if topic == "/gripper/point_c":
                    bag.write(topic, msg, now)
                elif topic == "/gripper/joint_command":
                    if stamped:
                        bag.write(topic, msg, now + late)
                    else:
                        bag.write("/gripper/force_command",
                                  msgs.Float64MultiArray(data=list(msg.effort)), now + late)
    good = analyze(tmp_path / "stamped", resimulate=True).resimulation
    bad = analyze(tmp_path / "unstamped", resimulate=True).resimulation
    assert good["max_difference_of_peak"] < 1e-12
    assert bad["max_difference_of_peak"] > 1e-3


def test_device_description_round_trips_the_mechanism_and_parameters(model):
    import yaml

    from flexgripper.nodes.device_status import _BlockDumper
    from flexgripper.nodes.recorder import device_metadata

    node, _, _ = lockstep_device(model, lockstep_timeout=0.25)
    (topic, msg), = node.description("/x/gripper.yaml")
    assert topic == "device_description"
    assert msg.data.startswith("mechanism: |")          # readable in ros2 topic echo
    d = yaml.safe_load(msg.data)
    assert d["mechanism"] == model.spec.source_text
    assert d["parameters"]["lockstep_timeout"] == 0.25
    meta = device_metadata(msg.data)
    assert meta["mechanism"] == model.spec.source_text and "0.25" in meta["parameters"]
    for text in ("a\n  trailing  \n", "tab\there\n", "\n\nleading", "plain"):
        assert yaml.safe_load(yaml.dump({"m": text}, Dumper=_BlockDumper))["m"] == text
    assert "device_description_error" in device_metadata("- not a mapping")
    assert "device_description_error" in device_metadata(": : :")


def test_setpoints_are_dated_by_when_they_were_published(tmp_path):
    """A recorder that takes a setpoint from its queue ahead of samples published before it
    logs it early; the analysis dates it by its publish time, between the two samples
    published around it, and the step's metrics do not move."""
    from flexgripper.analysis.replay import analyze
    from flexgripper.recording import BagWriter
    from flexgripper.standalone import controller_parameters, sim_parameters

    run = Standalone(params=sim_parameters(), controller=controller_parameters())
    seen = []
    run.bus.listen(lambda topic, msg, now: seen.append((topic, msg, now)))
    run.setpoint_at(0.0105, 20e-6)                     # between samples 10 and 11
    run.run(0.04)
    meta = {"mechanism": run.model.spec.source_text}
    results = {}
    for name, early in (("in_order", 0), ("logged_early", 8 * MS)):
        with BagWriter(tmp_path / name, metadata=meta) as bag:
            bag.add_topic("/gripper/point_c", msgs.PoseStamped, "sensor_data")
            bag.add_topic("/gripper/setpoint", msgs.Float64)
            for topic, msg, now in seen:
                if topic == "/gripper/point_c":
                    bag.write(topic, msg, now, now)
                elif topic == "/gripper/setpoint":
                    bag.write(topic, msg, now - early, now)   # logged 8 samples early
        results[name] = analyze(tmp_path / name).steps[0]
    a, b = results["in_order"], results["logged_early"]
    assert a["time"] == pytest.approx(0.0105, abs=1e-9)
    assert b["time"] == pytest.approx(a["time"], abs=1e-9)
    assert b["settling_time"] == pytest.approx(a["settling_time"], abs=1e-9)


def test_a_bag_without_our_metadata_takes_the_device_from_its_description(tmp_path):
    """As ``ros2 bag record`` writes it: no flexgripper metadata, but the latched
    device_description topic; the reader and the re-simulation use the device's own
    mechanism and engine settings from it."""
    import json

    from flexgripper.analysis.replay import analyze
    from flexgripper.recording import BagReader, BagWriter
    from flexgripper.standalone import sim_parameters

    run = Standalone(params=sim_parameters(overrides={"step_mode": "lockstep",
                                                      "max_frequency": 3000.0}))
    seen = []
    run.bus.listen(lambda topic, msg, now: seen.append((topic, msg, now)))
    run.sim_node.publish_all(run.device.description("gripper.yaml"))
    run.command_at(0.002, [0.04])
    run.run(0.02)
    with BagWriter(tmp_path / "bag") as bag:          # no run metadata
        for name, cls, qos in (("point_c", msgs.PoseStamped, "sensor_data"),
                               ("force_command", msgs.Float64MultiArray, "reliable"),
                               ("device_description", msgs.String, "latched")):
            bag.add_topic(f"/gripper/{name}", cls, qos)
        for topic, msg, now in seen:
            if topic.rsplit("/", 1)[-1] in ("point_c", "force_command", "device_description"):
                bag.write(topic, msg, now)
    meta = BagReader(tmp_path / "bag").run_metadata()
    assert meta["mechanism"] == run.model.spec.source_text
    assert json.loads(meta["parameters"])["max_frequency"] == 3000.0
    a = analyze(tmp_path / "bag", resimulate=True)
    assert "reduced (modes <= 3000 Hz)" in a.resimulation["engine"]
    assert a.resimulation["max_difference_of_peak"] < 1e-12
