"""The force driver: the DAC's levels, the latency against a command sent that much later,
the recording replayed through the driver, and bad fields refused by name."""

import numpy as np
import pytest
import yaml

from conftest import modal_reference
from flexgripper.actuation import Driver, DriverSpec
from flexgripper.errors import InputError
from flexgripper.mechanism.description import parse_mechanism
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone, sim_parameters

COUNT = 0.5 / (2 ** 16 - 1)           # the default 16-bit DAC over the piezo's [0, 0.5] N


def gripper_with(tmp_path, driver) -> str:
    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    doc["driver"] = driver
    path = tmp_path / "driven.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def efforts(mechanism, over, commands, T):
    """The piezo's effort in joint_states and point C's x at each sample."""
    s = Standalone(mechanism, params=sim_parameters(overrides={"marker_rate": 0.0,
                                                               "sensors": "ideal", **over}))
    got = []
    s.bus.listen(lambda topic, m, now: got.append((topic, m)),
                 topics=["/gripper/joint_states", "/gripper/point_c"])
    for t, f in commands:
        s.command_at(t, [f])
    s.run(T)
    js = [m.effort[-1] for topic, m in got if topic.endswith("joint_states")]
    pc = [m.pose.position.x for topic, m in got if topic.endswith("point_c")]
    return np.array(js), np.array(pc)


def test_the_dac_holds_each_force_on_its_levels():
    """Every force the device holds is a whole number of counts, the nearest to the
    command; the commands' own values come back with actuators: ideal."""
    rng = np.random.default_rng(3)
    commands = [(k * 1e-3, float(f)) for k, f in enumerate(rng.uniform(0, 0.05, 30))]
    held, _ = efforts(None, {}, commands, 0.0305)
    exact, _ = efforts(None, {"actuators": "ideal"}, commands, 0.0305)
    counts = held / COUNT
    assert np.max(np.abs(counts - np.round(counts))) < 1e-6
    assert np.max(np.abs(held - exact)) <= 0.5 * COUNT * (1 + 1e-9)
    assert np.count_nonzero(held != exact) > 25
    assert Driver([(0.0, 0.5)], DriverSpec()).counts == [pytest.approx(7.63e-6, rel=1e-3)]


def test_a_command_through_the_dac_at_once_takes_the_short_path_to_the_same_state():
    """The device's short path for a DAC that holds at once (the default driver) against
    its general path, command by command: within the limits, saturated both ways, ints,
    a tuple, an array('d'), a NaN, a wrong count and a string (refused by the general
    path, with its message): the same held forces, state, saturation, counts, logs and
    forces heard, to the bit."""
    from array import array

    from flexgripper import msgs
    from flexgripper.mechanism import load_model
    from flexgripper.nodes.device import DeviceNode
    from flexgripper.nodes.params import SIM_PARAMS, validate

    model = load_model(config_path("gripper.yaml"))
    commands = [[0.02], [0.7], [-0.1], [0], (0.031,), array("d", [0.012]), [float("nan")],
                [0.01, 0.02], ["x"], [0.4999999], [1e300]]

    def run(short: bool):
        logs, heard = [], []
        node = DeviceNode(model, validate({}, SIM_PARAMS), msgs,
                          log=lambda lvl, txt: logs.append((lvl, txt)))
        assert node._at_once is not None
        if not short:
            node._at_once = None
        node.on_applied.append(lambda t, f: heard.append((t, list(f))))
        states = []
        for k, c in enumerate(commands):
            node.command_values(c, "force_command", k * 1_000_000)
            states.append((node.sim.z.tolist(), node.sim.command.tolist(),
                           node.sim.saturated.tolist()))
        return states, heard, logs, (node.refused, node.saturation_events)

    short, general = run(True), run(False)
    assert short == general
    assert short[3] == (3, 3) and len(short[1]) == len(commands) - 3
    assert short[1][1][1] == [0.5] and short[1][2][1] == [0.0]


def test_a_latency_is_the_command_sent_that_much_later(tmp_path):
    """A 0.3 ms driver latency: point C moves exactly as the exact device's does when each
    command is sent 0.3 ms later (no DAC here, so the forces are the same)."""
    mech = gripper_with(tmp_path, {"dac_bits": 0, "latency": 3e-4})
    commands = [(0.002, 0.03), (0.0105, 0.01), (0.0123, 0.04)]
    _, late = efforts(mech, {}, commands, 0.03)
    _, sent_later = efforts(mech, {"actuators": "ideal"},
                            [(t + 3e-4, f) for t, f in commands], 0.03)
    _, on_time = efforts(mech, {"actuators": "ideal"}, commands, 0.03)
    assert np.max(np.abs(late - sent_later)) < 1e-12 * np.max(np.abs(late - late[0]))
    assert np.max(np.abs(late - on_time)) > 1e-7        # (it does move the response)


def test_a_recording_is_replayed_through_its_driver(tmp_path):
    """analyze --resimulate and identification take the force as the driver held it: on
    its DAC's levels and a whole sample late, the recording re-simulates to round-off."""
    from flexgripper.analysis.replay import analyze
    from flexgripper.standalone import controller_parameters

    mech = gripper_with(tmp_path, {"dac_bits": 12, "latency": 1e-3})
    s = Standalone(mech, params=sim_parameters(overrides={"marker_rate": 0.0}),
                   controller=controller_parameters(), record=tmp_path / "bag")
    s.setpoint_at(0.01, 2e-5)
    s.run(0.06)
    s.close()
    r = analyze(tmp_path / "bag", resimulate=True)
    assert r.resimulation["max_difference_of_peak"] < 1e-9
    assert r.extras["data"].provenance["driver"] == {
        "dac_bits": 12, "latency": 1e-3, "bandwidth": None,
        "note": "the force as the driver held it"}


@pytest.mark.parametrize("driver, words", [
    ({"dac_bits": 40}, "driver.dac_bits: must be a whole number of bits in [0, 32]"),
    ({"dac_bits": 12.5}, "driver.dac_bits"),
    ({"latency": -1e-3}, "driver.latency: must be a delay in [0, 1] s"),
    ({"latency": "soon"}, "driver.latency"),
    ({"bandwidth": -1e3}, "driver.bandwidth: must be a bandwidth in [0.1, 1e9] Hz"),
    ({"bandwidth": float("inf")}, "driver.bandwidth: must be a bandwidth"),
    ({"slew": 1e3}, "driver.slew: is not a field"),
    ([16], "driver: must be a mapping"),
])
def test_bad_driver_fields_are_refused_by_name(driver, words):
    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    doc["driver"] = driver
    with pytest.raises(InputError) as e:
        parse_mechanism(doc)
    assert words in str(e.value)


def test_the_drivers_bandwidth_is_the_full_models_matrix_exponential(tmp_path):
    """A driver of 200 Hz (no DAC): the effort published is c (1 - exp(-t / tau)) after a
    step to c, to round-off. Of 2 kHz: point C under 40 random commands is the full M, B,
    K's exact step with the lag's state (conftest.modal_reference: eigh and each mode's
    block expm) to 1e-6 of its peak (the device runs the reduced model), and analyze
    --resimulate replays the lag from the recording to 1e-9 of its peak."""
    import math

    from flexgripper.analysis.replay import analyze

    slow = gripper_with(tmp_path, {"dac_bits": 0, "bandwidth": 200.0})
    js, _ = efforts(slow, {}, [(0.0, 0.02)], 0.006)
    t = np.arange(js.size) * 1e-3                              # the step at the first sample
    want = 0.02 * -np.expm1(-t * 2 * math.pi * 200.0)
    assert np.max(np.abs(js - want)) < 1e-15 and want[1] < 0.02 * 0.75
    mech = gripper_with(tmp_path, {"dac_bits": 0, "bandwidth": 2000.0})
    tau = 1.0 / (2 * math.pi * 2000.0)
    rng = np.random.default_rng(5)
    commands = [(k * 1e-3, float(f)) for k, f in enumerate(rng.uniform(0, 0.05, 40))]
    bag = tmp_path / "bag"
    s = Standalone(mech, params=sim_parameters(overrides={"marker_rate": 0.0,
                                                          "sensors": "ideal"}), record=bag)
    got = []
    s.bus.listen(lambda topic, m, now: got.append(m.pose.position.x),
                 topics=["/gripper/point_c"])
    for tc, f in commands:
        s.command_at(tc, [f])
    s.run(0.045)
    s.close()
    model = s.model
    held = [f for _, f in commands] + [commands[-1][1]] * 5
    ref = modal_reference(model.M, model.K, model.B, model.input_matrix, model.controlled,
                          held, 1e-3, tau=tau)[:45]
    c = np.array(got[:45]) - model.spec.outputs[0].point[0]
    assert np.max(np.abs(c - ref)) < 1e-6 * np.max(np.abs(ref))
    r = analyze(bag, resimulate=True).resimulation
    assert r["max_difference"] < 1e-9 * r["recorded_peak"]


def test_the_peak_stress_is_the_lagged_forces(tmp_path):
    """A 200 Hz driver stepping to 0.18 N: the peak stress the device reports (checked at
    the instants inside each step, of the held forces' state plus the lag's) is the one of
    the engine driven by the lagged force itself on a 1 us grid, to 2e-3 (that grid's hold),
    and not the held step's, which would pass yield."""
    import math

    from flexgripper.dynamics import Engine

    mech = gripper_with(tmp_path, {"dac_bits": 0, "bandwidth": 200.0})
    s = Standalone(mech, params=sim_parameters(overrides={"marker_rate": 0.0,
                                                          "sensors": "ideal"}))
    s.command_at(0.0, [0.18])
    s.run(0.03)
    eng, h = Engine.build(s.model), 1e-6
    t = np.arange(int(round(0.03 / h))) * h
    lagged = eng.new().run((0.18 * -np.expm1(-t * 2 * math.pi * 200.0))[:, None], h)
    held = eng.new().run(np.full((t.size, 1), 0.18), h)
    assert float(held.stress.max()) > 1.0                      # the held step would yield
    assert s.device.sim.peak_stress_ratio == pytest.approx(float(lagged.stress.max()),
                                                           rel=2e-3)
    assert not s.device.sim.yielded


def test_the_lag_goes_into_the_device_when_an_object_is_placed(tmp_path):
    """A 2 kHz driver rings C after a step; placing an object mid-transient folds the lag's
    share into the device's state: every output is continuous across the placement, and
    the commands act at once while it is placed; a placement refused leaves the lag be."""
    mech = gripper_with(tmp_path, {"dac_bits": 0, "bandwidth": 2000.0})
    s = Standalone(mech, params=sim_parameters(overrides={"marker_rate": 0.0,
                                                          "sensors": "ideal"}))
    s.command_at(0.0, [0.3])
    s.run(0.0203)
    dev = s.device
    assert np.abs(dev.added.lag.z).max() > 0
    lag = dev.added.lag.z.copy()
    dev.params["object"] = "{shape: sphere, diameter: 5.0e-3, density: 2500.0}"
    ok, _ = dev.grip.on_place()                       # too large for the gap: refused ...
    assert not ok and np.array_equal(dev.added.lag.z, lag)   # ... and the lag goes on
    dev.params["object"] = "bead"
    before = np.array(dev.state_messages(0)[0].position)
    ok, _ = dev.grip.on_place()
    assert ok and not dev.added.lag.z.any()
    after = np.array(dev.state_messages(0)[0].position)
    assert np.max(np.abs(after - before)) <= 1e-12 * np.max(np.abs(before))
    s.command_at(0.0205, [0.28])                      # placed: the force acts at once
    s.run(0.0212)
    assert not dev.added.lag.z.any() and dev.state_messages(0)[0].effort[-1] == 0.28
