"""Disturbances: the floor's vibration on its criterion's one-third-octave curve, the
mechanism's response to it against the full model's matrix exponential, the thermal drift
against the uniform expansion, their replay from a recording, and bad inputs named."""

import math

import numpy as np
import pytest
import yaml
from scipy.signal import welch

from conftest import modal_reference
from flexgripper.disturbance import BANDS, Floor, band_velocity, rigid_translation
from flexgripper.errors import InputError
from flexgripper.paths import config_path
from flexgripper.standalone import Standalone, sim_parameters


def test_the_floor_sits_on_its_criterion():
    """VC-A at 1 kHz: the velocity in each one-third-octave band from 1 to 80 Hz, from a
    Welch estimate of the acceleration's spectrum over one period, is the criterion's
    (50 um/s from 8 Hz, 260 micro-g below) within 6 %; x and y are independent."""
    f = Floor("VC-A", 3, 1e-3)
    a = np.array([f.at(k) for k in range(2 ** 19)]).T
    freq, P = welch(a, fs=1000.0, nperseg=2 ** 16, axis=1)
    for fc in BANDS:
        band = (freq >= fc * 10 ** -0.05) & (freq < fc * 10 ** 0.05)
        for axis in (0, 1):
            v = math.sqrt(np.trapezoid(P[axis, band] / (2 * math.pi * freq[band]) ** 2,
                                       freq[band])) if hasattr(np, "trapezoid") else \
                math.sqrt(np.trapz(P[axis, band] / (2 * math.pi * freq[band]) ** 2,
                                   freq[band]))
            assert v == pytest.approx(band_velocity("VC-A", fc), rel=0.06), (fc, axis)
    assert band_velocity("VC-A", 10.0) == 50e-6
    assert band_velocity("VC-A", 4.0) == pytest.approx(260e-6 * 9.80665 / (2 * math.pi * 4))
    assert abs(np.corrcoef(a)[0, 1]) < 0.01
    again, other = Floor("VC-A", 3, 1e-3), Floor("VC-A", 4, 1e-3)
    assert np.array_equal(a[:, :100], np.array([again.at(k) for k in range(100)]).T)  # seeded
    assert not np.array_equal(a[:, :100], np.array([other.at(k) for k in range(100)]).T)


def _floor_file(tmp_path, rows) -> str:
    path = tmp_path / "floor.csv"
    path.write_text("t,ax,ay\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in rows))
    return str(path)


@pytest.mark.parametrize("full", [True, False])
def test_the_floor_response_is_the_full_models_matrix_exponential(tmp_path, full):
    """A recorded floor of 40 random accelerations held 1 ms each: point C's x, as the
    device publishes it, against the full M, B, K's exact step under the load -M r a
    (conftest.modal_reference: eigh and each mode's block expm): to 1e-7 of its peak, with
    every mode and with the reduced model alike (the floor's motion is far below the
    hinges' modes, which the reduced model takes statically)."""
    rng = np.random.default_rng(7)
    acc = rng.normal(0.0, 0.05, (40, 2))
    path = _floor_file(tmp_path, [(k * 1e-3, *a) for k, a in enumerate(acc)] + [(0.04, 0, 0)])
    s = Standalone(None, params=sim_parameters(overrides={
        "marker_rate": 0.0, "sensors": "ideal", "floor": path, "full_model": full}))
    got = []
    s.bus.listen(lambda topic, m, now: got.append(m.pose.position.x), topics=[
        "/gripper/point_c"])
    s.run(0.05)
    model = s.model
    inputs = np.vstack([acc, np.zeros((10, 2))])
    ref = modal_reference(model.M, model.K, model.B, -model.M @ rigid_translation(model),
                          model.controlled, inputs, 1e-3)[:50]
    rest = model.spec.outputs[0].point[0]
    c = np.array(got[:50]) - rest
    peak = np.max(np.abs(ref))
    assert peak > 1e-10
    err = np.max(np.abs(c - np.array(ref))) / peak
    assert err < 1e-7, err


def test_the_thermal_drift_is_the_uniform_expansion():
    """5 K at tau 0.1 s, no command: point C is at rest plus alpha dT(t) (p - p0), p0 the
    base's centroid, at every sample: 1.8 nm/K along x (C is 75 um off the axis of
    symmetry), 0.22 um/K along y."""
    s = Standalone(None, params=sim_parameters(overrides={
        "marker_rate": 0.0, "sensors": "ideal", "temperature_step": 5.0,
        "temperature_time_constant": 0.1}))
    got = []
    s.bus.listen(lambda topic, m, now: got.append(
        (m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.pose.position.x,
         m.pose.position.y)), topics=["/gripper/point_c"])
    s.run(0.3)
    model = s.model
    base = next(b for b in model.spec.bodies if b.grounded)
    p = np.asarray(model.spec.outputs[0].point)
    for t, x, y in got:
        dT = 5.0 * (1 - math.exp(-t / 0.1))
        want = p + 23.6e-6 * dT * (p - base.centroid)
        assert x == pytest.approx(want[0], abs=1e-15) and y == pytest.approx(want[1], abs=1e-15)
    assert 23.6e-6 * (p - base.centroid)[0] == pytest.approx(1.8e-9, rel=0.03)


def test_a_recording_with_floor_and_drift_is_replayed(tmp_path):
    """A closed-loop run on a workshop floor warming by 5 K: analyze --resimulate
    replays both from the recorded parameters, to 1e-9 of the peak."""
    from conftest import closed_loop_run
    from flexgripper.analysis.replay import analyze

    bag = tmp_path / "bag"
    closed_loop_run(bag, [(0.01, 20e-6)], 0.05, sim={
        "floor": "workshop", "temperature_step": 5.0, "temperature_time_constant": 0.05})
    a = analyze(bag, resimulate=True)
    r = a.resimulation
    assert r["max_difference"] < 1e-9 * r["recorded_peak"]


@pytest.mark.parametrize("value, message", [
    ("VC-Z", r"floor: VC-Z: no such file \(give none, a criterion: VC-A, VC-B"),
    ("rows", r"floor: .*floor.csv: line 4: time 0.001 s does not follow 0.002 s"),
    ("nan", r"floor: .*floor.csv: line 2: not finite"),
])
def test_bad_floors_are_refused_by_name(tmp_path, value, message):
    if value == "rows":
        value = _floor_file(tmp_path, [(0.0, 0, 0), (0.002, 0, 0), (0.001, 0, 0)])
    elif value == "nan":
        value = _floor_file(tmp_path, [(0.0, math.nan, 0), (0.002, 0, 0)])
    with pytest.raises(InputError, match=message):
        Standalone(None, params=sim_parameters(overrides={"floor": value}))


def test_a_drift_needs_the_materials_expansion(tmp_path):
    doc = yaml.safe_load(config_path("gripper.yaml").read_text())
    doc["material"] = {"name": "custom", "youngs_modulus": 70e9, "poisson_ratio": 0.35,
                       "density": 2700.0, "yield_strength": 276e6}
    path = tmp_path / "custom.yaml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(InputError, match="temperature_step: the material 'custom' has no "
                                         "thermal_expansion"):
        Standalone(str(path), params=sim_parameters(overrides={"temperature_step": 1.0}))
