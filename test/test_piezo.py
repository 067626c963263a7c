"""The piezo stack: its Prandtl-Ishlinskii loop against the analytic major loop, the exact
inverse, the creep against the log law, the series stiffness against a direct static solve,
the device driven in volts, the compensating controller, and bad fields refused by name."""

import math

import numpy as np
import pytest
import yaml
from hypothesis import given, settings, strategies as st

from flexgripper.dynamics import Engine
from flexgripper.errors import InputError
from flexgripper.mechanism import load_model
from flexgripper.mechanism.description import parse_mechanism
from flexgripper.paths import config_path
from flexgripper.piezo import Creep, PIModel, StackSpec, creep_weights
from flexgripper.standalone import Standalone, sim_parameters

SPEC = StackSpec()


@pytest.fixture(scope="module")
def models():
    return load_model(config_path("gripper.yaml")), load_model(config_path("gripper_piezo.yaml"))


def test_the_loop_is_the_pi_models_analytic_major_loop():
    """Two triangle cycles over 0..100 V: every point lies on the closed-form branches
    (ascending sum w max(v - r, r), descending sum w min(v + r, 100 - r)), the loop rises by
    exactly the range, and its width at mid-range is the 12 % asked for."""
    pi = SPEC.hysteresis_model()
    up, down = np.linspace(0.0, 100.0, 201), np.linspace(100.0, 0.0, 201)[1:]
    for cycle in range(2):
        for v in up[1:] if cycle else up:
            assert pi(v) == pytest.approx(pi.major_loop(v, 0.0, 100.0, True), abs=1e-12)
        for v in down:
            assert pi(v) == pytest.approx(pi.major_loop(v, 0.0, 100.0, False), abs=1e-12)
    top = pi.major_loop(100.0, 0.0, 100.0, True)
    bottom = pi.major_loop(0.0, 0.0, 100.0, True)
    assert top - bottom == pytest.approx(100.0, rel=1e-12)
    width = pi.major_loop(50.0, 0.0, 100.0, False) - pi.major_loop(50.0, 0.0, 100.0, True)
    assert width == pytest.approx(12.0, rel=1e-12)
    assert bottom == pytest.approx(0.0, abs=1e-12)           # at rest at 0 V: no extension
    # a minor loop inside it: rate independent, it closes on itself (return-point memory)
    pi.reset()
    trace = [pi(v) for v in (60.0, 30.0, 60.0)]
    assert trace[2] == pytest.approx(trace[0], abs=1e-12) and trace[1] < trace[0]


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(0.0, 100.0), min_size=1, max_size=60),
       st.floats(0.02, 0.3), st.integers(2, 12))
def test_the_inverse_undoes_the_model_exactly(volts, width, operators):
    """H^-1[H[v]] = v and H[H^-1[h]] = h along any voltage history, for any width."""
    pi = PIModel.from_width(width, 0.0, 100.0, operators)
    inv = pi.inverse()
    for v in volts:
        assert inv(pi(v)) == pytest.approx(v, abs=1e-9)
    pi.reset()
    inv = pi.inverse()
    for v in volts:
        h = 0.9 * v
        assert pi(inv(h)) == pytest.approx(h, abs=1e-9)


def test_creep_follows_the_log_law_and_steps_exactly():
    """1 % a decade from 0.1 s to 1e4 s: the step response is 1 + 0.01 log10(t / 0.1 s)
    within 1e-4 there; one step of 2 s equals 2000 of 1 ms to round-off."""
    g0, elements = creep_weights(0.01, 0.1, 1e4)
    assert g0 > 0 and all(c > 0 for _, c in elements)
    for t in np.logspace(-1, 4, 41):
        y = g0 + sum(c * (1 - math.exp(-t / tau)) for tau, c in elements)
        assert y == pytest.approx(1 + 0.01 * math.log10(t / 0.1), abs=1e-4)
    a, b = Creep(0.01, 0.1, 1e4), Creep(0.01, 0.1, 1e4)
    a.advance(1.0, 2.0)
    for _ in range(2000):
        b.advance(1.0, 1e-3)
    assert a.output(1.0) == pytest.approx(b.output(1.0), abs=1e-12)


def test_the_stacks_stiffness_in_series_is_the_direct_static_solve(models):
    """The stack in the assembly against the force-driven gripper solved by hand: with the
    mechanism's stiffness k_m = 1 / (b^T K0^-1 b) at the stack, the travel under V volts is
    k d V / (k + k_m) and point C moves that travel times its ratio; the published effort is
    the stack's force k_m times the travel; the first driven mode moves up."""
    force, piezo = models
    b = force.actuator_matrix[:, 0]
    x0 = np.linalg.solve(force.K, b)
    k_m = 1.0 / (b @ x0)
    k, d, V = SPEC.stiffness, SPEC.stroke_per_volt, 50.0
    travel = k * d * V / (k + k_m)
    u = np.linalg.solve(force.K + k * np.outer(b, b), k * d * V * b)     # the direct solve
    assert b @ u == pytest.approx(travel, rel=1e-9)
    eng = Engine.build(piezo)
    out = eng.static_outputs([V])
    row = eng.output_rows(("actuator", "pos"))[0]
    assert out[row] == pytest.approx(travel, rel=1e-8)
    assert out[eng.controlled_index] == pytest.approx(force.controlled @ u, rel=1e-8)
    assert out[eng.controlled_index] == pytest.approx(travel * (force.controlled @ x0) /
                                                      (b @ x0), rel=1e-8)
    s = Standalone(config_path("gripper_piezo.yaml"), params=sim_parameters(overrides={
        "marker_rate": 0.0, "sensors": "ideal", "actuators": "ideal"}))
    got = []
    s.bus.listen(lambda topic, m, now: got.append(m), topics=["/gripper/joint_states"])
    s.command_at(0.0, [V])
    s.run(0.2)                          # 0.2 s: the 1 % damped 7.9 kHz mode has settled
    assert got[-1].effort[-1] == pytest.approx(k_m * travel, rel=1e-6)
    assert got[-1].position[-1] == pytest.approx(travel, rel=1e-6)
    assert piezo.frequencies[1] > 5 * force.frequencies[0]


def test_the_device_traces_the_hysteresis_at_point_c():
    """Driven in volts by a slow triangle (quasi-static: 4 s against a 7.9 kHz mode), point
    C follows the stack's PI loop through the linear gain, to the model's precision; the
    ascending and descending branches differ by 12 % of the stroke at mid-range."""
    s = Standalone(config_path("gripper_piezo.yaml"), params=sim_parameters(overrides={
        "marker_rate": 0.0, "sensors": "ideal", "noise_seed": 0}))
    model = s.model
    gain = float(model.controlled @ np.linalg.solve(model.K, model.input_matrix[:, 0]))
    got = []
    s.bus.listen(lambda topic, m, now: got.append(m.pose.position.x), topics=[
        "/gripper/point_c"])
    s.device.stacks.stacks[0].creep = None     # the hysteresis alone
    volts = np.concatenate([np.linspace(0, 100, 2000), np.linspace(100, 0, 2000)[1:]])
    for k, v in enumerate(volts):
        s.command_at(k * 1e-3, [float(v)])
    s.run(len(volts) * 1e-3)
    x0 = model.spec.outputs[0].point[0]
    c = (np.array(got[1:len(volts) + 1]) - x0) / gain
    pi = SPEC.hysteresis_model()
    levels = [s.device.driver.level([v])[0] for v in volts]
    want = np.array([pi(v) for v in levels])
    assert np.max(np.abs(c - want)) < 0.05          # [V]: the 7.9 kHz mode's ringing
    assert c[2999] - c[999] == pytest.approx(12.0, abs=0.1)


def test_a_device_of_stacks_takes_volts_only():
    """force_command and joint_command are refused by a device of stacks, naming the
    topic it takes; a controller set to force_command is refused at start-up; a force
    TF for a stack's device is refused, naming the file."""
    from flexgripper import msgs
    from flexgripper.control.identified import load_identified
    from flexgripper.nodes.controller import ControllerNode, check_transfer_function
    from flexgripper.standalone import controller_parameters

    s = Standalone(config_path("gripper_piezo.yaml"), params=sim_parameters(overrides={
        "marker_rate": 0.0}))
    logs = []
    s.device.log = lambda level, text: logs.append(text)
    m = msgs.Float64MultiArray()
    m.data = [1.0]
    s.device.on_force_command(m)
    assert s.device.refused == 1 and "publish voltage_command" in logs[0]
    s.device.on_voltage_command(m)
    assert s.device.refused == 1
    assert s.device.stacks.stacks[0].voltage == pytest.approx(1.0, abs=2e-3)   # (a DAC count)
    ident = load_identified(config_path("identified_tf_piezo.yaml"))
    with pytest.raises(InputError, match="command_topic: 'force_command'.*voltage_command"):
        ControllerNode(s.model, ident.tf, controller_parameters(), msgs)
    with pytest.raises(InputError, match="tf_file: .*identified_tf.yaml is a transfer "
                                         "function from N.*takes V"):
        check_transfer_function(s.model, load_identified(config_path("identified_tf.yaml")),
                                config_path("identified_tf.yaml"))


def test_the_inverse_model_makes_the_hysteresis_harmless():
    """The closed loop on the piezo gripper, 20 um steps: with the inverse PI model point C
    is on its setpoint 8-20 ms after each step five times closer than on feedback alone."""
    from flexgripper.control.identified import load_identified
    from flexgripper.standalone import RunLog, controller_parameters

    plant = load_identified(config_path("identified_tf_piezo.yaml")).tf
    out = {}
    for comp in ("inverse", "none"):
        s = Standalone(config_path("gripper_piezo.yaml"),
                       params=sim_parameters(overrides={"marker_rate": 0.0, "noise_seed": 0}),
                       controller=controller_parameters(overrides={
                           "hysteresis_compensation": comp}), plant=plant, log=RunLog())
        for t, v in ((0.01, 20e-6), (0.06, 40e-6), (0.11, 20e-6)):
            s.setpoint_at(t, v)
        log = s.run(0.16)
        t, y = np.array(log.t), np.array(log.y)
        errs = []
        for t0, v in ((0.01, 20e-6), (0.06, 40e-6), (0.11, 20e-6)):
            w = (t > t0 + 0.008) & (t < t0 + 0.02)
            errs.append(abs(np.mean(y[w]) - v))
        out[comp] = max(errs)
    # the hysteresis left to the feedback: a 1.3 um lag 8-20 ms after a step; inverted: 0.2
    assert out["inverse"] < 0.2 * out["none"]
    assert out["inverse"] < 0.3e-6


def _mechanism(tmp_path, actuator):
    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    doc["actuators"] = [dict(doc["actuators"][0], **actuator)]
    if actuator.get("force_limits") is None:
        doc["actuators"][0].pop("force_limits", None)
    return doc


@pytest.mark.parametrize("stack, message", [
    ({"stiffness": -1.0}, r"actuators\[0\].stack.stiffness: must be a stiffness in "
                          r"\[1e3, 1e11\] N/m"),
    ({"voltage_limits": [10, 100]}, r"stack.voltage_limits: must be \[min, max\] in V, "
                                    r"min <= 0 <= max"),
    ({"hysteresis": 0.7}, r"stack.hysteresis: must be a width over the stroke in \[0, 0.5\)"),
    ({"creep_from": 10.0, "creep_to": 1.0}, r"stack.creep_to: must be after creep_from"),
    ({"colour": 1}, r"stack.colour: is not a field"),
    ({"stiffness": 1e25}, r"stack.stiffness: must be a stiffness in \[1e3, 1e11\] N/m"),
    ({"stroke_per_volt": 1e300}, r"stack.stroke_per_volt: must be a free stroke per volt"),
    ({"voltage_min": 5}, r"stack.voltage_min: is not a field: give voltage_limits"),
    ({"voltage_limits": [0, 1e6]}, r"stack.voltage_limits: must be .* within 10 kV"),
    ({"creep_from": 1e-4, "creep_to": 1e9}, r"stack.creep_to: .* within 12 decades"),
])
def test_bad_stack_fields_are_refused_by_name(tmp_path, stack, message):
    doc = _mechanism(tmp_path, {"stack": stack, "force_limits": None})
    with pytest.raises(InputError, match=message):
        parse_mechanism(doc)


def test_a_stack_with_force_limits_or_beside_a_force_actuator_is_refused(tmp_path):
    doc = _mechanism(tmp_path, {"stack": {}, "force_limits": [0.0, 0.5]})
    with pytest.raises(InputError, match="force_limits: a piezo stack is driven in volts"):
        parse_mechanism(doc)
    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    second = dict(doc["actuators"][0], name="stack2", stack={})
    second.pop("force_limits")
    doc["actuators"].append(second)
    with pytest.raises(InputError, match="either every actuator is a piezo stack"):
        parse_mechanism(doc)


def test_the_stack_command_measures_the_loop_and_the_creep_it_was_given(capsys, tmp_path):
    """flexgripper stack on the piezo gripper: the loop at point C is the datasheet's 12 %
    wide (within the creep and the dynamics it rides on), its stroke the linear gain's, and
    the creep 1 % a decade; a linear stack has neither; bad options are named."""
    import json

    from flexgripper.cli import main

    assert main(["stack", "--cycles", "1", "--period", "1", "--hold", "2", "--json",
                 "--plot", str(tmp_path / "s.png")]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["loop_width_of_stroke"] == pytest.approx(0.12, abs=0.01)
    assert r["stroke_at_c"] == pytest.approx(r["linear_stroke_at_c"], rel=0.01)
    assert r["creep_per_decade"] == pytest.approx(0.01, rel=0.05)
    assert (tmp_path / "s.png").stat().st_size > 10_000
    assert main(["stack", "--ideal", "--cycles", "1", "--period", "1", "--hold", "1",
                 "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert abs(r["loop_width_of_stroke"]) < 0.005 and abs(r["creep_per_decade"]) < 1e-6
    assert main(["stack", "--hold", "0", "--cycles", "0"]) == 2
    err = capsys.readouterr().err
    assert "--cycles: must be 1 to 100" in err and "--hold: must be in [0.2, 3600] s" in err
    assert main(["stack", "gripper"]) == 2
    assert "no piezo stack (actuators[].stack) to drive" in capsys.readouterr().err


def test_a_stack_device_keeps_its_state_refuses_nan_and_resets_to_rest():
    """A linear stack (actuators: ideal) still holds its voltage; a NaN voltage is refused
    naming voltage_command and the voltage kept; after a reset the modelled stack is at
    rest, and the same commands give the same samples as on a new device; a thermal drift
    of a stack mechanism is refused."""
    from flexgripper import msgs

    def command(s, v):
        m = msgs.Float64MultiArray()
        m.data = [v]
        s.device.on_voltage_command(m)

    ideal = Standalone(config_path("gripper_piezo.yaml"), params=sim_parameters(overrides={
        "marker_rate": 0.0, "actuators": "ideal"}))
    command(ideal, 50.0)
    assert ideal.device.stacks.voltages == [50.0] and ideal.device.sim.command.tolist() == [50.0]
    logs = []
    ideal.device.log = lambda level, text: logs.append(text)
    command(ideal, float("nan"))
    assert ideal.device.refused == 1 and ideal.device.stacks.voltages == [50.0]
    assert "voltage_command: must be finite voltages" in logs[0] and "[50.0] V" in logs[0]

    def samples(s):
        """C over 50 ms of four voltages, from the device's time now (run() runs until)."""
        got, t0 = [], s.bus.now_ns * 1e-9
        s.bus.listen(lambda topic, m, now: got.append(m.pose.position.x),
                     topics=["/gripper/point_c"])
        for k, v in enumerate((30.0, 80.0, 20.0, 60.0)):
            s.command_at(t0 + k * 0.01, [v])
        s.run(t0 + 0.05)
        return got

    params = sim_parameters(overrides={"marker_rate": 0.0, "sensors": "ideal"})
    used = Standalone(config_path("gripper_piezo.yaml"), params=params)
    samples(used)
    used.device.on_reset()
    st = used.device.stacks.stacks[0]
    assert st.voltage == st.h == st.effective == 0.0 and not any(st.creep.z)
    fresh = Standalone(config_path("gripper_piezo.yaml"), params=params)
    a, b = samples(used), samples(fresh)
    # the reset device's samples are the fresh one's, to the bit (the used device sent the
    # sample at its t0 before the reset: its first here is the fresh one's second)
    assert len(a) == 50 and a == b[1:]
    with pytest.raises(InputError, match="temperature_step: a thermal drift of a mechanism "
                                         "with a piezo stack is not modelled"):
        Standalone(config_path("gripper_piezo.yaml"), params=sim_parameters(overrides={
            "temperature_step": 1.0}))


def test_a_null_stack_is_no_stack_and_yaml_numbers_are_read(tmp_path):
    """``stack: null`` beside force_limits is a force actuator (not dropped); a second
    actuator of stacks in the piezo gripper is refused by flexgripper stack by name; the
    thermal expansion reads a YAML 1.1 number such as 23e-6 (a string to PyYAML)."""
    from flexgripper.cli import main
    from flexgripper.materials import Material

    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    doc["actuators"][0]["stack"] = None
    spec = parse_mechanism(doc)
    assert [a.name for a in spec.actuators] == [doc["actuators"][0]["name"]]
    assert spec.actuators[0].stack is None and spec.actuators[0].force_max > 0
    assert Material("x", 70e9, 0.3, 2700.0, 2e8, "23e-6").thermal_expansion == 23e-6
    with pytest.raises(InputError, match=r"thermal_expansion: must be a number in \[0, "):
        Material("x", 70e9, 0.3, 2700.0, 2e8, "hot")
    doc = yaml.safe_load(config_path("gripper_piezo.yaml").read_text())
    doc["actuators"].append(dict(doc["actuators"][0], name="second"))
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump(doc))
    assert main(["stack", str(path)]) == 2


def test_static_json_says_volts_for_a_stack(capsys):
    import json

    from flexgripper.cli import main

    assert main(["static", "gripper_piezo", "--json"]) == 0
    units = json.loads(capsys.readouterr().out)["units"]
    assert units["force"] == "V" and units["gain"] == "m/V, rad/V"
