"""Identification (SPEC section 5): excitation inside the limits, recovery of known systems,
the gripper against its own modes, validation, aliasing at 1 kHz, noise, YAML, MCAP, CLI."""

import argparse
import hashlib
import json
import math

import control
import numpy as np
import pytest
import yaml
from conftest import closed_loop_run

from flexgripper import msgs as m
from flexgripper.cli import identify as cli_identify
from flexgripper.control import excitation as ex
from flexgripper.control.identification import (ExperimentData, compare_with_model, identify,
                                                load_identified, load_recording,
                                                markov_parameters, model_frequency_response,
                                                nrmse, run_experiment, save_identified)
from flexgripper.dynamics import Engine
from flexgripper.errors import InputError
from flexgripper.mechanism import load_model, modal_table, unit_gains, yield_forces
from flexgripper.paths import config_path
from flexgripper.recording import BagWriter

T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def model():
    return load_model(config_path("gripper.yaml"))


@pytest.fixture(scope="module")
def engine(model):
    return Engine.build(model)


@pytest.fixture(scope="module")
def first_mode(model):
    row = modal_table(model, count=1)[0]
    static = float(unit_gains(model)["C"][0, 0])
    return row.frequency, row.damping_ratio, static


def sampled(G, u, dt):
    """y[k] of the continuous G driven by u held over each dt (python-control c2d, ZOH)."""
    return np.asarray(control.forced_response(control.c2d(G, dt, "zoh"), U=u).outputs).ravel()


def data_of(G, u, dt):
    return ExperimentData(dt * np.arange(u.size), u, sampled(G, u, dt), dt)


def mode(w_hz, zeta, gain=1.0):
    w = 2 * np.pi * w_hz
    return control.tf([gain * w * w], [1.0, 2 * zeta * w, w * w])


def pair_of(result, f_hz):
    return min((p for p in result.poles if p.is_pair), key=lambda p: abs(p.frequency - f_hz))


# ------------------------------------------------------------------------------ excitation


def test_signals_have_their_shape_and_levels():
    dt = 1e-4
    s = ex.step(0.01, dt, amplitude=0.2, offset=0.05, t_step=0.004)
    assert s.size == 100 and np.all(s[:40] == 0.05) and np.allclose(s[40:], 0.25)
    c = ex.chirp(1.0, dt, f0=10.0, f1=1000.0, amplitude=0.1, offset=0.2)
    assert c.size == 10000 and c[0] == pytest.approx(0.2) and c.max() <= 0.3 + 1e-12
    assert c.min() >= 0.1 - 1e-12
    # log sweep: the first 100 ms stay slow (10 Hz x 100^(0.1) = 16 Hz), the end is fast
    zero = np.flatnonzero(np.diff(np.sign(c - 0.2)) != 0)
    assert np.count_nonzero(zero < 1000) <= 4 and np.count_nonzero(zero > 9000) > 100
    p = ex.prbs(0.2, dt, amplitude=0.01, offset=0.02, clock_period=3e-4, nbits=6, seed=3)
    assert set(np.round(p, 12)) == {0.01, 0.03}
    held = p[:p.size // 3 * 3].reshape(-1, 3)
    assert np.all(held == held[:, :1])                     # changes only every clock period
    bits = (p[::3] > 0.02).astype(int)
    period = bits[:63]
    assert period.sum() == 32                              # an m-sequence: 2^(n-1) ones
    assert np.array_equal(bits[63:126], period)            # and period 2^n - 1
    other = ex.prbs(0.2, dt, amplitude=0.01, offset=0.02, clock_period=3e-4, nbits=6, seed=4)
    assert not np.array_equal(other, p)


@pytest.mark.parametrize("call, field", [
    (lambda: ex.chirp(1.0, 1e-3, f0=10, f1=600, amplitude=1.0), "f1"),
    (lambda: ex.chirp(1.0, 1e-3, f0=100, f1=50, amplitude=1.0), "f0"),
    (lambda: ex.chirp(1.0, 1e-3, f0=1, f1=50, amplitude=1.0, method="cubic"), "method"),
    (lambda: ex.prbs(1.0, 1e-4, amplitude=1.0, clock_period=2.5e-4), "clock_period"),
    (lambda: ex.prbs(1.0, 1e-4, amplitude=1.0, seed=-1), "seed"),
    (lambda: ex.step(1e-4, 1e-4, amplitude=1.0), "duration"),
    (lambda: ex.step(1.0, 1e-4, amplitude=float("nan")), "amplitude"),
    (lambda: ex.step(1.0, 0.0, amplitude=1.0), "dt"),
])
def test_bad_signal_parameters_are_named(call, field):
    with pytest.raises(InputError, match=rf"^{field}: "):
        call()


@pytest.mark.parametrize("kind", ["step", "chirp", "prbs"])
def test_safe_levels_keep_force_and_stress_inside_the_limits(model, engine, kind):
    dt = 1e-4
    shape = {"step": ex.step(0.1, dt, amplitude=1.0),
             "chirp": ex.chirp(1.0, dt, f0=10, f1=3000, amplitude=1.0),
             "prbs": ex.prbs(1.0, dt, amplitude=1.0)}[kind]
    lv = ex.safe_levels(model, shape, dt, engine=engine)
    fy = yield_forces(model)[0][0]
    u = lv.offset + lv.amplitude * shape
    lo, hi = model.force_limits[0]
    assert u.min() >= lo - 1e-15 and u.max() <= hi
    assert np.abs(u).max() <= 0.5 * fy * (1 + 1e-12)
    fine = engine.new().run(np.repeat(u, 10)[:, None], dt / 10).stress.max()   # here again
    assert fine <= 0.5 and fine == pytest.approx(lv.stress_ratio, rel=5e-3)
    peak = lv.stress_ratio
    if kind != "step":
        # a push-only actuator: the signal just touches 0 N; the resonance sets the level
        assert u.min() == pytest.approx(0.0, abs=1e-12)
        assert peak > 0.49 and u.max() < 0.2 * fy
    # static rule without a shape: the whole window [0, F_y / 2]
    st = ex.safe_levels(model)
    assert st.force_range == pytest.approx((0.0, 0.5 * fy))


def test_peak_stress_looks_between_the_samples(model, engine):
    dt = 1e-3                     # the 903 Hz mode rings faster than the samples
    u = ex.step(0.05, dt, amplitude=0.05)[:, None]
    sampled = engine.new().run(u, dt).stress.max()
    reference = engine.new().run(np.repeat(u, 200, axis=0), dt / 200).stress.max()
    assert ex.peak_stress(engine, u, dt) == pytest.approx(reference, rel=5e-3)
    # the engine itself looks between its samples too (Simulator.step / run)
    assert sampled == pytest.approx(reference, rel=0.02)


def test_a_sweep_through_the_resonance_gets_a_smaller_amplitude(model, engine):
    dt = 1e-4
    step = ex.safe_levels(model, ex.step(0.1, dt, amplitude=1.0), dt, engine=engine)
    sweep = ex.safe_levels(model, ex.chirp(2.0, dt, f0=100, f1=2000, amplitude=1.0,
                                           method="linear"), dt, engine=engine)
    # the step overshoots to about twice its height; the slow sweep rings up ~1/(2 zeta)
    assert 1.8 < 0.5 * yield_forces(model)[0][0] / step.amplitude < 1.97
    assert 10 < step.amplitude / sweep.amplitude < 60


def test_the_amplitude_search_takes_one_step_for_a_linear_peak_and_bisects_otherwise():
    # a linear device: the peak stress ratio is proportional to the amplitude
    calls = []

    def linear(a):
        calls.append(a)
        return 0.8 * a

    a, rho = ex._largest_within(linear, 2.0, 0.5, linear(2.0))
    assert a == pytest.approx(0.5 / 0.8, rel=1e-8) and rho <= 0.5
    assert len(calls) == 3        # a_max, the scaled step, and the peak reported
    # a stiffening one (peak ~ a^3): the largest amplitude within the target, from below
    a, rho = ex._largest_within(lambda a: a ** 3, 2.0, 0.5, 8.0)
    assert rho == a ** 3 <= 0.5 and a == pytest.approx(0.5 ** (1 / 3), rel=1e-6)


# ------------------------------------------------------------------------ Markov, known systems


def test_a_mode_above_nyquist_rings_at_its_alias():
    from flexgripper.control.aliasing import alias_frequency, damped_frequency

    # the gripper's 902.6 Hz mode sampled at 1 kHz rings like one at 97.4 Hz (and at 10 kHz
    # it is below Nyquist, seen as it is)
    assert alias_frequency(902.6, 1000.0) == pytest.approx(97.4, rel=1e-12)
    assert alias_frequency(1097.4, 1000.0) == pytest.approx(97.4, rel=1e-12)
    assert alias_frequency(902.6, 10000.0) == pytest.approx(902.6, rel=1e-12)
    # damped frequency f sqrt(1 - zeta^2); an overdamped mode does not ring
    assert damped_frequency(1000.0, 0.6) == pytest.approx(800.0, rel=1e-12)
    assert damped_frequency(1000.0, 1.5) == 0.0


def test_markov_parameters_solve_the_same_least_squares_as_control_markov():
    rng = np.random.default_rng(1)
    u, y = rng.normal(size=500), rng.normal(size=500)
    ours = markov_parameters(u, y, 40)
    np.testing.assert_allclose(ours, control.markov(y, u, 40), rtol=1e-10, atol=1e-13)
    y[[3, 77, 400]] = np.nan                     # missing samples are left out of the rows
    keep = np.flatnonzero(np.isfinite(y))
    Phi = np.array([[u[k - j] if k >= j else 0.0 for j in range(40)] for k in keep])
    np.testing.assert_allclose(markov_parameters(u, y, 40),
                               np.linalg.lstsq(Phi, y[keep], rcond=None)[0], rtol=1e-10,
                               atol=1e-13)


@pytest.mark.parametrize("dt", [1e-4, 2e-5])
def test_recovers_a_lightly_damped_second_order_system(dt):
    G = mode(900.0, 0.01, 7e-4)
    u = ex.prbs(0.6, dt, amplitude=0.01, offset=0.01, seed=2)
    r = identify(data_of(G, u, dt), 2)
    p = r.poles[0]
    assert len(r.poles) == 1 and p.is_pair
    assert p.frequency == pytest.approx(900.0, rel=1e-7)
    assert p.damping_ratio == pytest.approx(0.01, rel=1e-5)
    assert r.dc_gain == pytest.approx(7e-4, rel=1e-7)
    assert r.fit.validation_nrmse > 99.999
    np.testing.assert_allclose(np.polyval(r.denominator, 0.0), (2 * np.pi * 900) ** 2, rtol=1e-7)


def test_recovers_a_fourth_order_system_with_two_modes_and_a_zero():
    w1, w2 = 2 * np.pi * 300.0, 2 * np.pi * 1250.0
    num = np.polymul([1.0 / 800.0, 1.0], [1e-3 * w1 * w1 * w2 * w2])
    G = control.tf(num, np.polymul([1, 2 * 0.02 * w1, w1 * w1], [1, 2 * 0.005 * w2, w2 * w2]))
    dt = 1e-4
    u = ex.prbs(1.0, dt, amplitude=0.5, offset=0.5, clock_period=2e-4, seed=5)
    r = identify(data_of(G, u, dt), 4)
    assert [p.is_pair for p in r.poles] == [True, True]
    assert r.poles[0].frequency == pytest.approx(300.0, rel=1e-6)
    assert r.poles[0].damping_ratio == pytest.approx(0.02, rel=1e-5)
    assert r.poles[1].frequency == pytest.approx(1250.0, rel=1e-6)
    assert r.poles[1].damping_ratio == pytest.approx(0.005, rel=1e-4)
    assert r.dc_gain == pytest.approx(1e-3, rel=1e-6)
    # the zero at -800 rad/s is recovered too
    zeros = np.roots(r.numerator)
    assert np.min(np.abs(zeros + 800.0)) < 1e-3 * 800.0
    # the model simulates like python-control's own discretisation of its transfer function
    np.testing.assert_allclose(r.simulate(u), sampled(r.tf, u, dt), rtol=0,
                               atol=1e-9 * np.abs(r.data.y).max())


def test_a_mode_above_nyquist_is_placed_by_the_hint_and_otherwise_reported_as_an_alias():
    G = mode(900.0, 0.01, 7e-4)
    dt = 1e-3                                       # 1 kHz: Nyquist 500 Hz
    u = ex.prbs(10.0, dt, amplitude=0.01, offset=0.01, seed=2)
    d = data_of(G, u, dt)
    alias = identify(d, 2)
    p = alias.poles[0]
    assert p.s.imag / (2 * np.pi) == pytest.approx(1000.0 - 900.0 * math.sqrt(1 - 1e-4),
                                                   rel=1e-6)
    assert -p.s.real == pytest.approx(0.01 * 2 * np.pi * 900.0, rel=1e-6)   # decay rate
    assert alias.dc_gain == pytest.approx(7e-4, rel=1e-7)
    assert alias.fit.validation_nrmse > 99.999       # the samples cannot tell them apart
    placed = identify(d, 2, frequency_hint=850.0)
    q = placed.poles[0]
    assert q.frequency == pytest.approx(900.0, rel=1e-7)
    assert q.damping_ratio == pytest.approx(0.01, rel=1e-5)
    assert any("modulo 1000 Hz" in n for n in placed.notes)


# -------------------------------------------------------------------------------- the gripper


def test_gripper_at_10khz_against_its_own_first_mode(model, engine, first_mode):
    f1, z1, static = first_mode
    d = run_experiment(model, "prbs", dt=1e-4, duration=1.0, seed=1, engine=engine)
    v = run_experiment(model, "prbs", dt=1e-4, duration=1.0, seed=2, engine=engine)
    assert d.provenance["experiment"]["peak_stress_ratio"] <= 0.5
    assert d.provenance["mechanism_sha256"] == hashlib.sha256(
        config_path("gripper.yaml").read_text(encoding="utf-8").encode()).hexdigest()
    r = identify(d, 2, validation=v)
    c = compare_with_model(r, model)
    row = c.first_mode
    assert row.mode.number == 1
    assert abs(row.frequency_error) < 1e-4          # aim: 0.1 %
    assert abs(row.damping_error) < 5e-3            # aim: 10 %
    assert abs(c.dc_gain_error) < 1e-3               # mode 1 carries 100.09 % of the gain
    assert c.static_gain == pytest.approx(static)
    assert r.fit.validation_nrmse > 99.9
    assert "second experiment" in r.fit.validation
    # what is left is the quasi-static share of the higher modes (-0.09 % of the gain): with
    # a feedthrough term two poles reproduce the simulated device to round-off
    exact = compare_with_model(identify(d, 2, validation=v, feedthrough=True), model)
    assert abs(exact.first_mode.frequency_error) < 1e-9
    assert abs(exact.first_mode.damping_error) < 1e-7 and abs(exact.dc_gain_error) < 1e-8


def test_gripper_at_1khz_where_its_first_mode_is_above_nyquist(model, engine, first_mode):
    f1, z1, static = first_mode
    d = run_experiment(model, "chirp", dt=1e-3, duration=10.0, seed=1, engine=engine)
    placed = identify(d, 2, frequency_hint=900.0)
    c = compare_with_model(placed, model)
    assert c.first_mode.aliased
    assert abs(c.first_mode.frequency_error) < 1e-3
    assert abs(c.first_mode.damping_error) < 0.1
    assert abs(c.dc_gain_error) < 1e-3
    alias = identify(d, 2)
    ca = compare_with_model(alias, model)
    assert ca.first_mode is None                    # 97 Hz is no mode of the model ...
    assert any("alias of model mode 1" in n for n in ca.notes)   # ... but its alias
    sigma = z1 * 2 * np.pi * f1
    assert -alias.poles[0].s.real == pytest.approx(sigma, rel=1e-3)


def test_a_step_and_a_second_order_model_of_a_fourth_order_device(model, engine, first_mode):
    f1, z1, static = first_mode
    d = run_experiment(model, "step", dt=1e-4, engine=engine)
    assert d.u.max() <= model.force_limits[0, 1]
    r = identify(d, 4, validation=run_experiment(model, "prbs", dt=1e-4, duration=0.5,
                                                  engine=engine))
    assert abs(pair_of(r, f1).frequency / f1 - 1) < 1e-4
    assert abs(pair_of(r, f1).damping_ratio / z1 - 1) < 0.01
    assert r.dc_gain == pytest.approx(static, rel=1e-4)
    assert r.fit.validation_nrmse > 99.9


def test_sensor_noise_degrades_the_fit_gracefully(model, engine, first_mode):
    f1, z1, _ = first_mode
    clean = run_experiment(model, "prbs", dt=1e-4, duration=1.0, seed=3, engine=engine)
    sy = float(np.std(clean.y))
    fits, zerr = [], []
    for std in (0.0, 1e-8, 1e-7, 1e-6):
        d = clean.with_noise(std, seed=11)
        assert d.provenance.get("noise", {}).get("std", 0.0) == std
        r = identify(d, 2)
        fits.append(r.fit.validation_nrmse)
        zerr.append(abs(r.poles[0].damping_ratio / z1 - 1))
        assert abs(r.poles[0].frequency / f1 - 1) < 1e-3
        # what white noise alone costs: 100 (1 - std / std(y)) on noisy validation data, and
        # the error of a model estimated from noisy data on top (measured: 1.0 % at 1e-6)
        if std:
            assert r.fit.validation_nrmse == pytest.approx(
                100 * (1 - std / math.hypot(sy, std)), abs=0.05 + 40 * std / sy)
    assert fits == sorted(fits, reverse=True)
    assert zerr[2] < 0.02 and zerr[3] < 0.1


def test_validation_uses_only_the_held_out_samples():
    G = mode(500.0, 0.02, 1e-3)
    dt = 1e-4
    d = data_of(G, ex.prbs(0.5, dt, amplitude=1.0, offset=1.0, seed=1), dt)
    r = identify(d, 2, validation=0.3)
    assert r.fit.n_estimation == 3500 and r.fit.n_validation == 1500
    y = np.array(d.y)
    y[3500:] += 0.2 * np.std(y)                     # a disturbance in the held-out part
    spoiled = identify(ExperimentData(d.t, d.u, y, dt), 2, validation=0.3)
    assert spoiled.poles[0].frequency == pytest.approx(r.poles[0].frequency, rel=1e-9)
    assert spoiled.fit.validation_nrmse < r.fit.validation_nrmse - 10
    assert nrmse(y, y) == 100.0 and nrmse(y, np.full_like(y, y.mean())) == pytest.approx(0.0)


def test_identify_refuses_bad_requests():
    G = mode(500.0, 0.02, 1e-3)
    d = data_of(G, ex.prbs(0.2, 1e-4, amplitude=1.0, offset=1.0), 1e-4)
    for kwargs, field in (({"order": 9}, "order"), ({"order": 1}, "order"),
                          ({"validation": 0.95}, "validation"),
                          ({"frequency_hint": -5}, "frequency_hint"),
                          ({"markov_length": 5}, "markov_length")):
        with pytest.raises(InputError, match=field):
            identify(d, **{"order": 2, **kwargs})
    with pytest.raises(InputError, match="does not vary"):
        identify(ExperimentData(d.t, np.zeros(d.n), np.zeros(d.n), 1e-4))
    with pytest.raises(InputError, match="same length"):
        ExperimentData(d.t, d.u[:-1], d.y, 1e-4)


def test_model_frequency_response_is_the_full_model(model):
    w = 2 * np.pi * np.array([10.0, 902.0, 5000.0])
    b, c = model.input_matrix[:, 0], model.controlled
    # the direct solve, Jacobi-scaled: the elastic model's K spans metres and radians of
    # stiff faces (condition 1e11, 6e4 scaled), and unscaled its error moved with BLAS's
    # blocking from 1e-8 to 1e-6
    d = 1.0 / np.sqrt(np.diag(model.K))
    direct = [(c * d) @ np.linalg.solve(d[:, None] * (model.K - wi ** 2 * model.M
                                                       + 1j * wi * model.B) * d[None, :],
                                        b * d) for wi in w]
    # 902 Hz is 14 Hz above the first mode (Q 50): there the response moves 67 times the
    # mode's frequency error, and eigh's is 1-4e-8 on a model whose fastest mode is 16 MHz
    # (measured 0.7e-6 on scipy 1.17, 1.9e-6 on 1.11)
    np.testing.assert_allclose(model_frequency_response(model, w), direct, rtol=5e-6)


# ------------------------------------------------------------------------------------- YAML


@pytest.fixture(scope="module")
def identified(model, engine):
    d = run_experiment(model, "prbs", dt=1e-4, duration=0.5, seed=4, engine=engine)
    return identify(d, 3, feedthrough=True)


def test_yaml_round_trip(identified, tmp_path):
    path = save_identified(identified, tmp_path / "tf.yaml", header="a header\nline two")
    text = path.read_text()
    assert text.startswith("# a header\n# line two\n")
    back = load_identified(path)
    np.testing.assert_array_equal(back.numerator, identified.numerator)
    np.testing.assert_array_equal(back.denominator, identified.denominator)
    assert back.dc_gain == identified.dc_gain and back.order == 3
    assert [p.s for p in back.poles] == [p.s for p in identified.poles]
    assert back.fit == identified.fit and back.method == identified.method
    assert back.provenance == yaml.safe_load(text)["provenance"]
    assert back.provenance["experiment"]["kind"] == "prbs"
    assert back.provenance["mechanism"] == "paper_gripper"
    assert back.sampling_period == 1e-4 and back.output["unit"] == "m"
    u = identified.data.u
    np.testing.assert_allclose(back.simulate(u), identified.simulate(u), rtol=0,
                               atol=1e-9 * np.abs(identified.data.y).max())


_DROP = object()


def _mutate(doc, key, value):
    doc = json.loads(json.dumps(doc))
    if value is _DROP:
        doc.pop(key)
    elif callable(value):
        value(doc)
    else:
        doc[key] = value
    return doc


@pytest.mark.parametrize("key, value, message", [
    ("denominator", lambda d: d["denominator"].__setitem__(0, 0.0),
     r"denominator\[0\]: must be nonzero"),
    ("dc_gain", 1.0, r"dc_gain: 1.0 does not match"),
    ("poles", lambda d: d["poles"][0].__setitem__("real", d["poles"][0]["real"] * 2),
     r"poles\[0\]: .*not a root of the denominator"),
    ("order", 5, r"order: is 5 but the denominator has degree 3"),
    ("numerator", _DROP, r"numerator: must be a non-empty list"),
    ("numerator", lambda d: d["numerator"].__setitem__(1, "x"),
     r"numerator\[1\]: must be a finite"),
    ("gain", 1.0, r"gain: is not a field"),
    ("output", {"name": "C.x", "unit": "mm"}, r"output.unit: must be m or rad"),
    ("sampling_period", -1.0, r"sampling_period: must be > 0"),
    ("fit", lambda d: d["fit"].__setitem__("estimation_nrmse_percent", None),
     r"fit.estimation_nrmse_percent: is required"),
])
def test_bad_yaml_is_refused_naming_the_field(identified, tmp_path, key, value, message):
    doc = _mutate(identified.to_dict(), key, value)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match=message) as err:
        load_identified(path)
    assert str(path) in str(err.value)


def test_unreadable_yaml_is_named(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("numerator: [1, 2\n")
    with pytest.raises(InputError, match=r"broken.yaml: not valid YAML at line"):
        load_identified(path)
    with pytest.raises(InputError, match="cannot read"):
        load_identified(tmp_path / "absent.yaml")


def test_shipped_identified_tf_is_the_gripper(model, first_mode):
    f1, z1, static = first_mode
    path = config_path("identified_tf.yaml")
    r = load_identified(path)
    head = path.read_text(encoding="utf-8").splitlines()[:6]
    assert any("regenerate: flexgripper identify gripper" in line for line in head)
    # identified from the mechanism file as it is now (else: regenerate it)
    assert r.provenance["mechanism_sha256"] == hashlib.sha256(
        config_path("gripper.yaml").read_text(encoding="utf-8").encode()).hexdigest()
    c = compare_with_model(r, model)
    assert abs(c.first_mode.frequency_error) < 1e-3
    assert abs(c.first_mode.damping_error) < 0.1
    assert abs(c.dc_gain_error) < 1e-3
    assert r.fit.validation_nrmse > 99
    assert r.input["unit"] == "N" and r.output == {"name": "C.x", "quantity": "displacement",
                                                   "unit": "m"}


# ------------------------------------------------------------------------------------- MCAP


def write_run(path, data, *, jitter=0.2, drop=(), stamps="same", metadata=None, seed=0):
    """A recording of ``data`` as the simulation node and a controller would make it: point
    C's absolute pose every period, stamped with the sample instant (with timing jitter),
    and a force command when it changes, logged half a period after the sample that
    starts its period is logged (a controller's reply to it)."""
    rng = np.random.default_rng(seed)
    dt_ns = data.dt * 1e9
    x0 = 0.075e-3
    with BagWriter(path, metadata=metadata or {}) as bag:
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        last = None
        for k in range(data.n):
            tk = T0 + int(round(k * dt_ns))
            t_sample = tk + int(rng.uniform(-jitter, jitter) * dt_ns)
            if data.u[k] != last:
                bag.write("/gripper/force_command", m.Float64MultiArray(data=[float(data.u[k])]),
                          t_sample + 30_000 + int(0.5 * dt_ns))
                last = data.u[k]
            if k in drop:
                continue
            msg = m.PoseStamped()
            msg.header.frame_id = "gripper_base"
            stamp = t_sample if stamps == "same" else (k * int(dt_ns) if stamps == "sim" else 0)
            m.time_from_ns(stamp, msg.header.stamp)
            msg.pose.position.x = x0 + float(data.y[k])
            msg.pose.position.y = 9.71e-3
            bag.write("/gripper/point_c", msg, t_sample + 30_000)


@pytest.mark.parametrize("stamps, jitter", [("same", 0.2), ("sim", 0.1), ("none", 0.1)])
def test_mcap_round_trip(model, engine, first_mode, tmp_path, stamps, jitter):
    f1, z1, static = first_mode
    d = run_experiment(model, "prbs", dt=1e-4, duration=0.4, seed=5, clock_period=2e-4,
                       engine=engine)
    drop = set(range(2000, 2006)) | {2500}
    write_run(tmp_path / "run", d, jitter=jitter, drop=drop, stamps=stamps,
              metadata={"mechanism_yaml": model.spec.source_text})
    r = load_recording(tmp_path / "run")
    assert r.n == d.n and r.dt == pytest.approx(1e-4, rel=2e-5)
    np.testing.assert_allclose(np.diff(r.t), r.dt, rtol=1e-9)
    assert r.missing == len(drop) and np.all(np.isnan(r.y[sorted(drop)]))
    np.testing.assert_array_equal(r.u, d.u)                 # the force held, exactly
    ok = np.isfinite(r.y)
    np.testing.assert_allclose(r.y[ok], d.y[ok], rtol=0, atol=1e-18)
    assert r.output_name == "C.x" and r.input_name == "piezo"
    assert r.provenance["mechanism"] == "paper_gripper"
    assert r.provenance["grid"]["gaps"] == 2 and r.provenance["grid"]["longest_gap"] == 6
    res = identify(r, 2)
    c = compare_with_model(res, model)
    assert abs(c.first_mode.frequency_error) < 1e-4
    assert abs(c.first_mode.damping_error) < 1e-2
    assert abs(c.dc_gain_error) < 1e-3
    assert res.fit.validation_nrmse > 99.9


def test_mcap_file_and_missing_topic(model, engine, tmp_path):
    d = run_experiment(model, "step", dt=1e-4, duration=0.05, engine=engine)
    write_run(tmp_path / "run", d, jitter=0.0)
    mcap = next((tmp_path / "run").glob("*.mcap"))
    r = load_recording(mcap)                                # the .mcap file alone
    assert r.n == d.n and r.input_name == "force"           # no run metadata: generic names
    with pytest.raises(InputError, match=r"no topic '/robot/point_c'.*topics: "
                                         r"/gripper/force_command, /gripper/point_c"):
        load_recording(mcap, point_topic="/robot/point_c")


def test_huge_force_commands_leave_a_parameter_unbounded_not_an_overflow(tmp_path):
    """A closed-loop recording whose every 5th force command is 1e300 N (the driver held
    them at its limit): the fit hardly determines a pole, whose interval would pass a
    float's range -- it is left out and said so, the others given, the file round-trips."""
    import copy

    from flexgripper.recording import BagReader

    closed_loop_run(tmp_path / "run", [(0.01, 2e-5), (0.05, 3e-5)], 0.08)
    reader = BagReader(tmp_path / "run")
    with BagWriter(tmp_path / "huge", metadata=reader.run_metadata()) as bag:
        for topic, info in reader.summary().topics.items():
            bag.add_topic(topic, info.type)
        k = 0
        for msg in reader.messages():
            out = msg.msg
            if msg.topic == "/gripper/force_command":
                if k % 5 == 0:
                    out = copy.deepcopy(out)
                    out.data = [1e300]
                k += 1
            bag.write(msg.topic, out, msg.log_time_ns, msg.publish_time_ns)
    data = load_recording(tmp_path / "huge", point_topic="/gripper/point_c_measured")
    r = identify(data, 2)
    (note,) = [n for n in r.notes if "do not bound" in n]
    assert note.startswith("the fit's residuals do not bound pole") and \
        note.endswith("no 95% interval")
    assert "dc_gain" in r.intervals
    for iv in r.intervals.values():
        assert all(math.isfinite(v) for v in (iv.value, iv.std, iv.low, iv.high))
    save_identified(r, tmp_path / "tf.yaml")
    assert load_identified(tmp_path / "tf.yaml").intervals.keys() == r.intervals.keys()


# -------------------------------------------------------------------------------------- CLI


def run_cli(argv):
    parser = argparse.ArgumentParser(prog="flexgripper")
    sub = parser.add_subparsers(dest="command")
    cli_identify.add_parser(sub)
    args = parser.parse_args(["identify", *argv])
    return args.run(args)


def test_cli_identifies_the_gripper(tmp_path, capsys, first_mode):
    f1, z1, static = first_mode
    out, png = tmp_path / "tf.yaml", tmp_path / "bode.png"
    assert run_cli(["gripper", "--dt", "1e-3", "--duration", "5", "--noise", "1e-8",
                    "-o", str(out), "--plot", str(png), "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    comp = doc["comparison"]
    assert comp["poles"][0]["model_mode"] == 1 and comp["poles"][0]["above_nyquist"]
    assert abs(comp["poles"][0]["frequency_error"]) < 1e-3
    assert abs(comp["poles"][0]["damping_error"]) < 0.1
    assert doc["result"]["fit"]["validation_nrmse_percent"] > 99
    assert f"{f1:.3f} Hz" in doc["frequency_hint"]
    r = load_identified(out)
    assert r.provenance["noise"]["std"] == 1e-8 and r.sampling_period == 1e-3
    assert "regenerate: flexgripper identify gripper --experiment prbs --order 2 --dt 0.001" \
        in out.read_text()
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_cli_text_output_and_recording(tmp_path, capsys, model, engine):
    d = run_experiment(model, "prbs", dt=1e-4, duration=0.4, seed=8, engine=engine)
    write_run(tmp_path / "run", d, metadata={"mechanism_yaml": model.spec.source_text})
    assert run_cli([str(tmp_path / "run"), "--validation", "0.25"]) == 0
    text = capsys.readouterr().out
    assert "from the recording's run metadata" in text
    assert "model mode 1:" in text and "the last 25 % of the record" in text


@pytest.mark.parametrize("argv, message", [
    (["gripper", "--order", "9"], "--order"),
    (["gripper", "--noise", "-1"], "--noise"),
    (["gripper", "--frequency-hint", "fast"], "--frequency-hint"),
])
def test_cli_bad_input_is_named(argv, message):
    with pytest.raises(InputError, match=message):
        run_cli(argv)


def test_recording_written_by_rosbags_in_another_namespace(model, engine, tmp_path):
    """A bag as `ros2 bag record -s mcap` writes it (rosbags, Jazzy types), namespace /robot:
    the default topic names are found there, and the data identify the same mode."""
    from rosbags.rosbag2 import StoragePlugin
    from rosbags.rosbag2 import Writer as RosbagsWriter
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types
    d = run_experiment(model, "prbs", dt=1e-4, duration=0.3, seed=9, engine=engine)
    path = tmp_path / "ros2bag"
    with RosbagsWriter(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        fc = writer.add_connection("/robot/force_command", "std_msgs/msg/Float64MultiArray",
                                   typestore=ts)
        pc = writer.add_connection("/robot/point_c", "geometry_msgs/msg/PoseStamped",
                                   typestore=ts)
        layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
        for k in range(d.n):
            t = T0 + k * 100_000
            cmd = T["std_msgs/msg/Float64MultiArray"](layout=layout,
                                                     data=np.array([d.u[k]], dtype=np.float64))
            writer.write(fc, t + 70_000, bytes(ts.serialize_cdr(cmd, fc.msgtype)))
            header = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                frame_id="gripper_base")
            pose = T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=0.075e-3 + d.y[k], y=9.71e-3, z=0.0),
                orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0))
            msg = T["geometry_msgs/msg/PoseStamped"](header=header, pose=pose)
            writer.write(pc, t + 50_000, bytes(ts.serialize_cdr(msg, pc.msgtype)))
    r = load_recording(path)
    assert r.provenance["topics"]["point"] == "/robot/point_c"
    np.testing.assert_array_equal(r.u, d.u)
    np.testing.assert_allclose(r.y, d.y, rtol=0, atol=1e-18)
    res = identify(r, 2)
    c = compare_with_model(res, model)
    assert abs(c.first_mode.frequency_error) < 1e-4 and abs(c.first_mode.damping_error) < 0.01


@pytest.mark.parametrize("budget", [1000, 7])     # whole samples a pass; a sample split
def test_peak_stress_between_samples_is_streamed_in_bounded_passes(engine, monkeypatch,
                                                                    budget):
    """The substeps that resolve a mode between coarse samples are simulated in passes of
    bounded length (a 10 ms period asked for 7 GB at once): the same peak as one pass of
    all of them, and a sampling period that would need too many is refused by its name."""
    F = np.random.default_rng(5).uniform(0.0, 0.1, (60, 1))
    dt = 2e-3
    monkeypatch.setattr(ex, "_SUBSTEPS_PER_PASS", 10**9)
    whole = ex.peak_stress(engine, F, dt)                     # one pass
    monkeypatch.setattr(ex, "_SUBSTEPS_PER_PASS", budget)
    assert ex.peak_stress(engine, F, dt) == pytest.approx(whole, rel=1e-12)
    monkeypatch.setattr(ex, "_MAX_SUBSTEPS", 100)
    with pytest.raises(InputError, match=r"^duration: 0.12 s sampled every 0.002 s needs"):
        ex.peak_stress(engine, F, dt)
