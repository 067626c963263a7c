"""The controller designed for a transport's delay (``loop_delay``): the delayed plant's
exact sampling, the feedback stable across the delays, the closed loop of the node logic
with a late command, and the controller's report of how old its samples are."""

import math

import numpy as np
import pytest
from scipy.signal import lfilter

from flexgripper.control.controller import design_controller, predicted_step
from flexgripper.control.identified import load_identified
from flexgripper.control.delays import delay_grid
from flexgripper.control.plants import UncertaintySet, _zadd, discretize, scaled_plant
from flexgripper.errors import InputError
from flexgripper.paths import config_path

TS = 1e-3
DELAY = 2e-3                      # the tests' design (one design, cached for the session)


@pytest.fixture(scope="module")
def plant():
    return load_identified(config_path("identified_tf.yaml")).tf


@pytest.fixture(scope="module")
def designs(plant):
    """(the sampled design, the design for DELAY)."""
    return (design_controller(plant, TS, 0.0, 0.5, 0.01),
            design_controller(plant, TS, 0.0, 0.5, 0.01, loop_delay=DELAY))


def _radius(design, b, a) -> float:
    """Spectral radius of the loop of ``design`` on the plant (b, a)."""
    P = _zadd(np.convolve(a, design.ctrl_den), np.convolve(b, design.ctrl_num))
    return float(np.abs(np.roots(P)).max())


# ------------------------------------------------------------------ the delayed plant
def test_a_delay_of_whole_periods_shifts_the_sampled_plant(plant):
    b0, a0 = discretize(plant, TS)
    for m in (1, 2, 5):
        b, a = discretize(plant, TS, m * TS)
        np.testing.assert_allclose(a, a0, rtol=0, atol=1e-12)
        np.testing.assert_allclose(b[:m], 0.0, atol=1e-16 * abs(b0).max())
        np.testing.assert_allclose(b[m:m + b0.size], b0, rtol=1e-9, atol=1e-12 * abs(b0).max())


@pytest.mark.parametrize("delay", [0.137e-3, 0.5e-3, 0.999e-3, 1.37e-3, 2.8e-3])
def test_a_fractional_delay_is_the_continuous_plant_held_late(plant, delay):
    """Against python-control's ZOH of the plant on a grid 1000 times finer, driven by the
    same held inputs shifted by the delay (whole fine steps)."""
    sub = 1000
    rng = np.random.default_rng(3)
    u = rng.normal(size=150)
    b, a = discretize(plant, TS, delay)
    bf, af = discretize(plant, TS / sub)
    k = int(round(delay / TS * sub))
    uf = np.r_[np.zeros(k), np.repeat(u, sub)][:u.size * sub]
    ref = lfilter(bf, af, uf)[::sub]
    got = lfilter(b, a, u)
    assert np.abs(got - ref).max() < 1e-8 * np.abs(ref).max()


def test_the_delayed_plant_is_continuous_in_the_delay(plant):
    b0, _ = discretize(plant, TS)
    b_small, _ = discretize(plant, TS, 1e-9 * TS)
    b1, _ = discretize(plant, TS, TS)
    b_late, _ = discretize(plant, TS, TS * (1 - 1e-7))
    n = max(b_small.size, b0.size)

    def pad(x):
        return np.pad(x, (0, n + 1 - x.size))
    assert np.abs(pad(b_small) - pad(b0)).max() < 1e-6 * abs(b0).max()
    assert np.abs(pad(b_late) - pad(b1)).max() < 1e-5 * abs(b0).max()
    # and its static gain is the plant's whatever the delay
    for tau in (0.0, 0.3e-3, 1.7e-3):
        b, a = discretize(plant, TS, tau)
        assert math.isclose(b.sum() / a.sum(), b0.sum() / discretize(plant, TS)[1].sum(),
                            rel_tol=1e-9)


def test_the_delay_grid():
    assert delay_grid(0.0, TS) == ()
    assert delay_grid(3e-3, TS, 1) == pytest.approx((1e-3, 2e-3, 3e-3))
    assert delay_grid(2.5e-3, TS, 2) == pytest.approx((0.5e-3, 1e-3, 1.5e-3, 2e-3, 2.5e-3))
    assert delay_grid(0.3e-3, TS, 1) == pytest.approx((0.3e-3,))
    assert delay_grid(2.2e-3, TS, 1) == pytest.approx((1e-3, 2e-3, 2.2e-3))


# ------------------------------------------------------------------ the design
def test_the_sampled_design_does_not_survive_a_tenth_of_a_period_of_delay(plant, designs):
    sampled, _ = designs
    assert _radius(sampled, *discretize(plant, TS)) < 1.0
    assert _radius(sampled, *discretize(plant, TS, 0.1 * TS)) > 1.05


def test_a_design_for_a_loop_delay_is_stable_across_it(plant, designs):
    """Every plant of a finer uncertainty set than the tuning's, at every 0.1 ms of delay
    from none to loop_delay: stable, and damped as the design reports."""
    _, d = designs
    worst = 0.0
    for tau in np.arange(0.0, DELAY + 1e-12, 0.1e-3):
        for f, g, z in UncertaintySet(points=13).scales():
            worst = max(worst, _radius(d, *discretize(scaled_plant(plant, f, g, z), TS, tau)))
    assert worst < 1.0
    assert worst <= d.report["worst_spectral_radius"] + 5e-3
    assert d.report["uncertainty"]["delays"] == pytest.approx(list(delay_grid(DELAY, TS, 1)))
    assert d.report["loop_delay"] == DELAY and d.delay == DELAY / 2


def test_the_designs_report_the_delay_they_tolerate(plant, designs):
    """tolerated_delay: every plant of the set stable at each scanned delay up to it, and
    some unstable at the next (or the scan's end, the settling time)."""
    sampled, d = designs
    assert sampled.report["tolerated_delay"] == 0.0
    scales = UncertaintySet().scales()

    def worst(design, tau):
        return max(_radius(design, *discretize(scaled_plant(plant, f, g, z), TS, tau))
                   for f, g, z in scales)
    assert worst(sampled, 0.05 * TS) >= 1.0
    tol = d.report["tolerated_delay"]
    assert DELAY <= tol <= 0.01 + 1e-12
    assert all(worst(d, tau) < 1.0 for tau in np.linspace(0.0, tol, 9))


def test_the_delayed_design_follows_its_nominal_plant_exactly(plant, designs):
    """The shaping is the nominal plant's (half the loop delay): on it the step has no
    overshoot and reaches the setpoint; a delay anywhere in [0, loop_delay] leaves it a
    few percent."""
    _, d = designs
    y = predicted_step(d, steps=300)
    assert y.max() <= 1.0 + 1e-6 and abs(y[-1] - 1.0) < 1e-3
    for tau in (0.0, DELAY):
        y = predicted_step(d, discretize(plant, TS, tau), 300)
        assert y.max() < 1.06 and abs(y[-1] - 1.0) < 1e-3


@pytest.mark.parametrize("bad", [-1e-3, math.nan, math.inf, 0.02])
def test_a_bad_loop_delay_is_refused_by_name(plant, bad):
    with pytest.raises(InputError, match="loop_delay"):
        design_controller(plant, TS, 0.0, 0.5, 0.01, loop_delay=bad)


def test_a_bad_loop_delay_parameter_is_refused_by_name():
    from flexgripper.standalone import controller_parameters

    for bad in (-1e-3, 0.5, "soon"):
        with pytest.raises(InputError, match="loop_delay"):
            controller_parameters(overrides={"loop_delay": bad})


# ------------------------------------------------------------------ the closed loop
def _latent_mechanism(tmp_path, latency: float):
    text = config_path("gripper.yaml").read_text()
    assert "\ndamping:" in text and "driver:" not in text.split("sensors:")[0]
    path = tmp_path / "latent.yaml"
    path.write_text(text.replace("\ndamping:", f"\ndriver: {{latency: {latency!r}}}\n"
                                               f"damping:", 1))
    return path


def _run(mechanism, loop_delay: float):
    from flexgripper.standalone import Standalone, controller_parameters, sim_parameters

    s = Standalone(mechanism=mechanism, params=sim_parameters(),
                   controller=controller_parameters(overrides={"loop_delay": loop_delay}))
    s.setpoint_at(0.01, 2e-5)
    log = s.run(0.06)
    return s, np.frombuffer(log.t), np.frombuffer(log.y)


@pytest.mark.parametrize("latency", [0.5e-3, 1e-3, 1.7e-3])
def test_the_node_logic_closes_the_loop_through_a_late_driver(tmp_path, designs, latency):
    """The device's driver acting each command ``latency`` after its sample (as a transport
    does): the controller for loop_delay 2 ms is within 2.5 % of the 20 um step 40 ms after
    it, overshoots less than 8 %, well below yield; the sampled design at 0.5 ms swings past
    yield."""
    mech = _latent_mechanism(tmp_path, latency)
    s, t, y = _run(mech, DELAY)
    after = t >= 0.01
    assert y[after].max() < 20e-6 * 1.08        # (predicted: 3.9 % at 1 ms off nominal)
    end = t > 0.05                 # (the feedback's slowest pole: 0.989 a sample)
    assert np.abs(y[end] - 20e-6).max() < 0.025 * 20e-6
    stress = s.device.sim.peak_stress_ratio
    assert 0.05 < stress < 0.15
    if latency == 0.5e-3:
        s0, _, y0 = _run(mech, 0.0)
        assert np.abs(y0).max() > 3 * 20e-6 and s0.device.sim.peak_stress_ratio > 1.0


# ------------------------------------------------------------------ the samples' age
def test_the_controller_reports_its_samples_age_and_warns_past_its_loop_delay():
    from flexgripper import msgs
    from flexgripper.mechanism import load_model
    from flexgripper.nodes import diag
    from flexgripper.nodes.controller import ControllerNode
    from flexgripper.standalone import controller_parameters

    model = load_model(config_path("gripper.yaml"))
    plant = load_identified(config_path("identified_tf.yaml")).tf
    # (the design for 2 ms stays stable with 10 ms of delay: its tolerated_delay)
    for loop_delay, age_ms, warned in ((0.0, 0.0, False), (0.0, 0.2, True),
                                       (DELAY, 0.8, False), (DELAY, 4.0, False),
                                       (DELAY, 5.5, True)):
        logs = []
        c = ControllerNode(model, plant, controller_parameters(
            overrides={"loop_delay": loop_delay}), msgs, log=lambda lvl, txt: logs.append(txt))
        for k in range(20):
            stamp = k * 1_000_000
            c.take(stamp, 0.0, stamp + int(age_ms * 1e6) + (k % 2) * 1000)
            c.command(stamp)
        (_, arr), = c.diagnostics(20_000_000)
        (_, values, level), = diag.read(arr)
        assert float(values["loop_delay"]) == loop_delay
        assert float(values["sample_age_mean"]) == pytest.approx(age_ms * 1e-3 + 0.5e-6)
        assert float(values["sample_age_max"]) == pytest.approx(age_ms * 1e-3 + 1e-6)
        late = [t for t in logs if "loop_delay" in t]
        assert bool(late) == warned and (level == 1) == warned           # (WARN)
        # the window starts again at each report
        (_, arr), = c.diagnostics(21_000_000)
        (_, values, _), = diag.read(arr)
        assert float(values["sample_age_mean"]) == 0.0


def test_in_process_samples_have_no_age():
    from flexgripper.standalone import Standalone, controller_parameters

    s = Standalone(controller=controller_parameters())
    ages, add = [], s.controller.age.add
    s.controller.age.add = lambda age: (ages.append(age), add(age))
    s.setpoint_at(0.01, 2e-5)
    s.run(0.02)
    assert len(ages) == 21 and set(ages) == {0}


def test_the_controller_warns_of_a_driver_slower_than_its_feedback_tolerates(tmp_path, designs):
    from flexgripper import msgs
    from flexgripper.mechanism import load_model
    from flexgripper.nodes.controller import ControllerNode
    from flexgripper.standalone import controller_parameters

    plant = load_identified(config_path("identified_tf.yaml")).tf
    model = load_model(_latent_mechanism(tmp_path, 1e-3))
    for loop_delay, warned in ((0.0, True), (DELAY, False)):
        logs = []
        ControllerNode(model, plant, controller_parameters(overrides={"loop_delay": loop_delay}),
                       msgs, log=lambda lvl, txt: logs.append((lvl, txt)))
        late = [t for lvl, t in logs if lvl == "warn" and "driver acts about 1 ms" in t]
        assert bool(late) == warned, logs
    logs = []
    ControllerNode(load_model(config_path("gripper.yaml")), plant, controller_parameters(),
                   msgs, log=lambda lvl, txt: logs.append(txt))
    assert not [t for t in logs if "driver" in t]


def test_a_delayed_plant_keeps_its_delay_as_a_transfer_function(plant):
    """z_tf (the estimator's check and the margins read the plants through it): its
    frequency response is the polynomials' in z^-1, delay and all."""
    from flexgripper.control.plants import _zpoly_at, z_tf

    for tau in (0.0, 0.5e-3, 3e-3):
        b, a = discretize(plant, TS, tau)
        G = z_tf(b, a, TS)
        w = 2 * np.pi * np.array([50.0, 300.0, 480.0])
        zi = np.exp(-1j * w * TS)
        np.testing.assert_allclose(G(1 / zi), _zpoly_at(b, zi) / _zpoly_at(a, zi),
                                   rtol=1e-9)
        assert len(G.poles()) == max(b.size, a.size) - 1


def test_a_pid_controller_warns_at_any_delay_whatever_loop_delay_says():
    """loop_delay is the robust design's: a PID's diagnostics say 0 and its warning does
    not trust it."""
    from flexgripper import msgs
    from flexgripper.mechanism import load_model
    from flexgripper.nodes import diag
    from flexgripper.nodes.controller import ControllerNode
    from flexgripper.standalone import controller_parameters

    model = load_model(config_path("gripper.yaml"))
    plant = load_identified(config_path("identified_tf.yaml")).tf
    logs = []
    c = ControllerNode(model, plant, controller_parameters(
        overrides={"loop_delay": 0.003, "design": "pid"}), msgs,
        log=lambda lvl, txt: logs.append(txt))
    for k in range(5):
        c.take(k * 1_000_000, 0.0, k * 1_000_000 + 1_400_000)
    (_, arr), = c.diagnostics(5_000_000)
    (_, values, level), = diag.read(arr)
    assert float(values["loop_delay"]) == 0.0 and level == 1
    assert any("beyond the 0.05 ms" in t for t in logs), logs


@pytest.mark.parametrize("argv, says", [
    (["--loop-delay", "nan"], "--loop-delay: must be a delay in [0, 0.1] s"),
    (["--loop-delay", "-0.001"], "--loop-delay: must be a delay in [0, 0.1] s"),
    (["--loop-delay", "0.05"], "--loop-delay: must be a delay [s] from 0 to 10 control "
                               "periods and the settling time (0.01 s here)"),
    (["--loop-delay", "0.002", "--rate", "10000"], "(0.001 s here)")])
def test_a_bad_loop_delay_option_is_refused_by_name_at_once(capsys, monkeypatch, argv, says):
    """Before the mechanism is loaded (whose FEMs a first run solves for minutes)."""
    from flexgripper import cli

    monkeypatch.setattr("flexgripper.standalone.load_model",
                        lambda *a: pytest.fail("the mechanism was loaded"))
    code = cli.main(["run", "--no-record", *argv])
    assert code == 2 and says in capsys.readouterr().err
