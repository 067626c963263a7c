"""Controller design and closed-loop quality, measured on the full simulator."""

import copy
import math

import numpy as np
import pytest
import yaml

from flexgripper.analysis.metrics import step_metrics
from flexgripper.control.controller import (UncertaintySet, design_controller, design_pid,
                                            discretize, predicted_step, scaled_plant)
from flexgripper.control.evaluate import step_on_device
from flexgripper.control.identification import load_identified
from flexgripper.dynamics import Engine
from flexgripper.errors import InputError
from flexgripper.mechanism import load_model, unit_gains
from flexgripper.paths import config_path


@pytest.fixture(scope="module")
def plant():
    return load_identified(config_path("identified_tf.yaml")).tf


@pytest.fixture(scope="module")
def designs(plant):
    return {Ts: design_controller(plant, Ts, 0.0, 0.5) for Ts in (1e-3, 1e-4)}


@pytest.fixture(scope="module")
def devices():
    return {name: Engine.build(load_model(config_path(f)), full=True) for name, f in
            (("nominal", "gripper.yaml"), ("thin", "gripper_thin.yaml"),
             ("thick", "gripper_thick.yaml"), ("lowdamp", "gripper_lowdamp.yaml"))}


def closed_loop(engine, design, r=20e-6, T=0.3):
    """(sampled metrics, between-samples metrics, commands, yielded) on the full simulator."""
    T = min(T, 1000 * design.Ts) if design.Ts < 1e-3 else T   # 0.1 s at 10 kHz
    run = step_on_device(engine, design, r, T)
    return run.sampled, run.continuous, run.commands, run.yielded


def test_prediction_matches_the_linear_loop_on_the_identified_model(plant, designs):
    d = designs[1e-3]
    y = predicted_step(d, steps=60)
    assert y[-1] == pytest.approx(1.0, abs=1e-6)
    assert d.report["predicted_overshoot_percent"] < 0.5
    assert d.report["predicted_settling_time"] <= 0.01
    # the nominal loop tracks its reference exactly: feedback has nothing to do
    b, a = discretize(plant, d.Ts)
    ref = np.convolve(np.ones(60), d.ref)[:60]
    np.testing.assert_allclose(y, ref, atol=1e-9)


@pytest.mark.parametrize("Ts", [1e-3, 1e-4])
def test_robust_stability_over_the_uncertainty_set(plant, designs, Ts):
    """Every plant of the set, also between the design's sample points, is stable."""
    d = designs[Ts]
    unc = UncertaintySet(points=25)
    for f, g, z in unc.scales():
        b, a = discretize(scaled_plant(plant, f, g, z), Ts)
        den = np.polyadd(np.zeros(1), np.convolve(a, d.ctrl_den))
        n = max(len(den), len(np.convolve(b, d.ctrl_num)))
        P = np.pad(den, (0, n - len(den))) + np.pad(np.convolve(b, d.ctrl_num),
                                                   (0, n - len(np.convolve(b, d.ctrl_num))))
        assert np.abs(np.roots(P)).max() < 1.0
    assert d.report["worst_spectral_radius"] < 1.0


def test_margins_reported(designs):
    for d in designs.values():
        r = d.report
        assert r["phase_margin_deg"] > 25
        assert r["gain_margin_db"] > 4
        assert 20 < r["closed_loop_bandwidth_hz"] < 500
        assert r["stability_margin"] > 0.3


def test_nominal_step_at_1khz_meets_the_spec(designs, devices):
    """20 um at the default rates: <= 2 % overshoot, 2 % settling within 10 ms (the
    setpoint arrives a control period before the law sees it in the nodes: 9 ms here),
    steady-state error below 0.1 %; on the samples the device publishes, and between them."""
    ms, mf, us, yielded = closed_loop(devices["nominal"], designs[1e-3])
    assert ms.overshoot <= 2.0 and ms.settling_time <= 0.009
    assert abs(ms.steady_state_error) < 0.1
    assert mf.overshoot <= 2.0 and mf.settling_time <= 0.01
    assert us.min() >= 0.0 and not yielded


def test_nominal_and_variants_at_10khz(designs, devices):
    for name, eng in devices.items():
        ms, mf, us, yielded = closed_loop(eng, designs[1e-4])
        assert ms.overshoot <= (2.0 if name == "nominal" else 10.0), name
        assert mf.overshoot <= (2.0 if name == "nominal" else 10.0), name
        assert abs(ms.steady_state_error) < 0.1, name
        assert ms.settling_time is not None and ms.settling_time <= 0.01, name


def test_variants_at_1khz_stay_stable_and_reach_the_setpoint(designs, devices):
    """At 1 kHz the mode is above Nyquist: the same controller keeps every variant stable and
    without steady-state error; the softer device overshoots by about its gain excess (the
    limit this control rate sets; README, 'Closed loop')."""
    for name in ("thin", "thick", "lowdamp"):
        ms, mf, us, yielded = closed_loop(devices[name], designs[1e-3], T=0.4)
        assert abs(ms.steady_state_error) < 0.1, name
        assert ms.settling_time is not None and ms.settling_time < 0.2, name
        assert not yielded
        assert ms.overshoot < 45.0, name       # measured: thin 24 %, thick 17 %, lowdamp 1 %


def test_the_design_beats_a_plain_pid(plant, designs, devices):
    pid = design_pid(plant, 1e-3, 0.0, 0.5)
    ms_pid, _, _, _ = closed_loop(devices["nominal"], pid, T=0.1)
    ms, _, _, _ = closed_loop(devices["nominal"], designs[1e-3], T=0.1)
    assert ms_pid.overshoot > 20 * max(ms.overshoot, 0.5)
    pid10 = design_pid(plant, 1e-4, 0.0, 0.5)
    ms_pid10, _, _, _ = closed_loop(devices["nominal"], pid10, T=0.1)
    ms10, _, _, _ = closed_loop(devices["nominal"], designs[1e-4], T=0.1)
    # at 10 kHz the PID settles too, but later and with overshoot (measured: 8.4 %, 24 ms
    # against 0.00003 %, 7 ms)
    assert ms_pid10.settling_time is not None and ms10.settling_time is not None
    assert ms_pid10.overshoot > 5.0 and ms_pid10.overshoot > 20 * max(ms10.overshoot, 0.1)
    assert ms_pid10.settling_time > 2 * ms10.settling_time


def test_anti_windup(plant, designs, devices):
    """A push-only piezo cannot pull: a setpoint below the rest position (which the node
    refuses, but the law must survive) holds 0 N for 100 ms; the loop must come out of it
    without wind-up. And a setpoint beyond the actuator's reach holds the upper limit and
    recovers."""
    d = designs[1e-3]
    law, sim = d.new(), devices["nominal"].new()
    ys, sat, us, ws = [], [], [], []
    for k in range(400):
        r = 40e-6 if k < 100 else -10e-6 if k < 200 else 20e-6
        y = sim.controlled()
        u = law.step(r, y)
        sat.append(law.saturated)
        ys.append(y)
        us.append(u)
        ws.append(law.w)
        sim.set_force([u])
        sim.advance(1e-3, 1e-4)
    assert all(sat[110:200]) and max(us[110:200]) == 0.0     # held at 0 N
    # conditional integration: held at the lower limit, the integrator never moves down
    assert all(b >= a for a, b in zip(ws[110:200], ws[111:200]))
    assert abs(ys[199]) < 5e-3 * 40e-6        # at rest (the 1 % mode rings down: 18 ms)
    # out of 100 ms at the limit into a step up: the shaped reference starts from the
    # unreachable -10 um, so the clipped feedforward rings the 1 % mode and it settles far
    # later than a step from rest (9 ms; measured 88 ms), which the node avoids by refusing
    # such a setpoint; a wound-up integrator would not come back at all
    m = step_metrics(np.arange(400) * 1e-3, np.array(ys), 0.2, 20e-6, start=0.0)
    assert m.settling_time < 0.15
    assert ys[-1] == pytest.approx(20e-6, rel=1e-3)
    law, sim = d.new(), devices["nominal"].new()
    for k in range(300):
        r = 500e-6 if k < 100 else 20e-6      # 500 um needs 0.72 N, the piezo gives 0.5 N
        u = law.step(r, sim.controlled())
        if k == 99:
            assert law.saturated and u == 0.5
        sim.set_force([u])
        sim.advance(1e-3, 1e-4)
    assert sim.controlled() == pytest.approx(20e-6, rel=0.02)


def test_bad_designs_are_refused(plant):
    import control
    with pytest.raises(InputError, match="right half plane"):
        design_controller(control.tf([1], [1, -1]), 1e-3, 0, 1)
    with pytest.raises(InputError, match="settling_time"):
        design_controller(plant, 1e-3, 0, 1, settling_time=1e-3)
    with pytest.raises(InputError, match="limits"):
        design_controller(plant, 1e-3, 1.0, 0.0)
    with pytest.raises(InputError, match="feedforward_gain"):
        design_controller(plant, 1e-3, 0, 1, feedforward_gain=-1)


def test_the_reference_move_is_minimum_jerk_and_the_feedback_integrates(designs):
    from flexgripper.control.controller import _min_jerk

    np.testing.assert_allclose(_min_jerk(np.array([0.0, 0.5, 1.0])), [0.0, 0.5, 1.0],
                               atol=1e-15)
    # at rest at both ends: the move leaves and reaches them as 10 h^3 (no velocity, no
    # acceleration)
    h = 1e-4
    assert _min_jerk(h) == pytest.approx(10 * h ** 3, rel=1e-3)
    assert 1.0 - _min_jerk(1.0 - h) == pytest.approx(10 * h ** 3, rel=1e-3)
    for d in designs.values():      # C(z) has its integrator: a pole at z = 1
        assert d.ctrl_den.sum() == pytest.approx(0.0, abs=1e-12)


def test_variant_files_are_the_gripper_but_for_what_they_change():
    base = yaml.safe_load(config_path("gripper.yaml").read_text())
    for f, edit in (("gripper_thin.yaml", ("thickness", 0.9)), ("gripper_thick.yaml",
                                                               ("thickness", 1.1)),
                    ("gripper_lowdamp.yaml", ("damping", 0.5))):
        v = yaml.safe_load(config_path(f).read_text())
        expect = copy.deepcopy(base)
        expect["name"] = v["name"]
        if edit[0] == "thickness":
            for h in expect["hinges"]:
                h["thickness"] = h["thickness"] * edit[1]
            for h, hv in zip(expect["hinges"], v["hinges"]):
                assert hv["thickness"] == pytest.approx(h["thickness"], rel=1e-12)
                hv["thickness"] = h["thickness"]
        else:
            expect["damping"]["ratios"] = [r * edit[1] for r in expect["damping"]["ratios"]]
        assert v == expect, f
    thin, thick = (load_model(config_path(f)) for f in ("gripper_thin.yaml",
                                                          "gripper_thick.yaml"))
    nominal = load_model(config_path("gripper.yaml"))
    k = lambda m: 1 / unit_gains(m)["C"][0, 0]  # noqa: E731
    assert k(thin) / k(nominal) == pytest.approx(0.75, abs=0.03)    # "roughly -25 % stiffness"
    assert k(thick) / k(nominal) == pytest.approx(1.30, abs=0.03)
    assert thin.frequencies[0] < nominal.frequencies[0] < thick.frequencies[0]
    assert math.isclose(nominal.frequencies[0], 888.7, rel_tol=1e-3)


def test_a_held_setpoints_sums_are_reused_to_the_bit(designs):
    """The law reuses its setpoint sums while the setpoint fills its whole history: the
    same commands and references, bit for bit, as a law that sums every step, across held
    and changing setpoints, zeros of both signs, a hold and a reset."""
    d = designs[1e-3]
    fast, every = d.new(), d.new()
    rng = np.random.default_rng(3)
    n = fast.r_hist.maxlen
    r, y = 0.0, 0.0
    reused = 0
    for k in range(3000):
        if rng.random() < 0.02:                          # a new setpoint, held a while
            r = float(rng.choice([0.0, -0.0, 1e-5, 2e-5, rng.normal() * 1e-5]))
        if k == 1000:
            fast.hold(r, 0.05)
            every.hold(r, 0.05)
        if k == 2000:
            fast.reset()
            every.reset()
        y = 0.9 * y + 0.1 * r + rng.normal() * 1e-8
        every._held_n = 0                                # (sums this step afresh)
        reused += fast._held_n >= n
        u_fast, u_every = fast.step(r, y), every.step(r, y)
        assert (u_fast, fast.y_ref, fast.w) == (u_every, every.y_ref, every.w)
        assert math.copysign(1, u_fast) == math.copysign(1, u_every)
    assert reused > 1500                                 # (most steps reuse them)
