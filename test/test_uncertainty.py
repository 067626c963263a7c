"""Identification from noisy recordings: intervals that cover the truth as often as they
say, the sensor's response in the model, the residual tests that catch a wrong structure,
and the intervals in the file."""

import dataclasses

import numpy as np
import pytest

from flexgripper.control.era import identify
from flexgripper.control.excitation import prbs
from flexgripper.control.identified import load_identified, save_identified
from flexgripper.control.recorded import load_recording
from flexgripper.errors import InputError
from flexgripper.standalone import Standalone, sim_parameters

DT, LEAD, T = 1e-3, 0.3, 1.2          # 1 kHz; at rest first, then a PRBS of force
SEEDS = range(20)


def record(path, seed: int):
    """A PRBS experiment on the device at 1 kHz, read by its default sensor (noise seed
    ``seed``), recorded; returns the device's true first mode [Hz] and static gain."""
    s = Standalone(params=sim_parameters(overrides={"marker_rate": 0.0, "noise_seed": seed,
                                                    "diagnostics_rate": 0.1}),
                   record=path)
    for k, f in enumerate(prbs(T, DT, amplitude=0.012, offset=0.012)):
        s.command_at(LEAD + k * DT, [float(f)])
    s.run(LEAD + T + 0.002)
    s.close()
    from flexgripper.mechanism import unit_gains

    name, axis = s.model.spec.controlled_output
    return s.model.frequencies[0], float(unit_gains(s.model)[name][axis][0])


@pytest.fixture(scope="module")
def fits(tmp_path_factory):
    """For each seed: (identified with a feedthrough, strictly proper, strictly proper with
    the sensor ignored), and the truth (f1, static gain)."""
    out = []
    for seed in SEEDS:
        bag = tmp_path_factory.mktemp("noisy") / "bag"
        truth = record(bag, seed)
        data = load_recording(bag, point_topic="/gripper/point_c_measured")
        ft = identify(data, 2, frequency_hint=888.0, feedthrough=True)
        strict = identify(data, 2, frequency_hint=888.0) if seed < 3 else None
        blind = identify(dataclasses.replace(data, sensor=None), 2,
                         frequency_hint=888.0) if seed < 3 else None
        out.append((ft, strict, blind, truth))
    return out


def test_f1_is_within_its_95_percent_interval_over_20_seeds(fits):
    """The device's first mode lies inside the reported 95 % interval for at least 17 of
    20 noise seeds (a 95 % interval misses more than 3 times in 20 with probability 1.6 %),
    and the estimates scatter across the seeds as much as their standard errors say: the
    intervals are neither too narrow nor too wide. So do the damping and the static gain."""
    f1 = np.array([r.intervals["f1"].value for r, *_ in fits])
    sd = np.array([r.intervals["f1"].std for r, *_ in fits])
    inside = sum(truth[0] in r.intervals["f1"] for r, _, _, truth in fits)
    assert inside >= 17
    assert 0.6 < np.std(f1, ddof=1) / np.mean(sd) < 1.6
    assert abs(np.mean(f1) - fits[0][3][0]) < 3 * np.mean(sd) / np.sqrt(len(fits)) + 1e-4
    for name in ("zeta1", "dc_gain"):          # (20 draws: their spread is known to 16 %)
        v = np.array([r.intervals[name].value for r, *_ in fits])
        assert 0.6 < np.std(v, ddof=1) / np.mean([r.intervals[name].std for r, *_ in fits]) \
            < 1.6, name
    dc = np.array([r.intervals["dc_gain"].value for r, *_ in fits])
    assert abs(np.mean(dc) / fits[0][3][1] - 1) < 1e-4       # unbiased: the truth's statics
    assert np.mean(sd) < 2e-3 and all(r.intervals["f1"].low > 0 for r, *_ in fits)


def test_the_residual_tests_catch_a_structure_that_misses_the_static_part(fits):
    """The device's higher modes act quasi-statically between samples: the strictly proper
    two-pole model misses that, its f1 lies several of its standard errors off, and the
    residuals' correlation with the input says so; with the feedthrough they are white."""
    for ft, strict, _, truth in fits[:3]:
        assert not any("residuals are correlated" in n for n in ft.notes)
        assert any("residuals are correlated with the input" in n for n in strict.notes)
        iv = strict.intervals["f1"]
        assert abs(iv.value - truth[0]) > 3 * iv.std


def test_the_sensors_response_is_part_of_the_model(fits):
    """Read through the 5 kHz sensor the plant looks delayed by 32 us. The two-pole model
    with the sensor's response in it finds the mode; without it, the fit puts the delay
    into the mode (f1 off by many standard errors) -- unless a feedthrough takes it up, which
    then is no longer the plant's static part alone."""
    for ft, strict, blind, truth in fits[:3]:
        assert ft.data.sensor == (5000.0, 0)
        assert abs(ft.intervals["f1"].value - truth[0]) < 3.5 * ft.intervals["f1"].std
        aware = abs(strict.intervals["f1"].value - truth[0])
        unaware = abs(blind.intervals["f1"].value - truth[0])
        assert unaware > 10 * blind.intervals["f1"].std and unaware > 4 * aware
    assert "sensor" in fits[0][0].provenance


def test_intervals_are_saved_and_read_back(fits, tmp_path):
    r = fits[0][0]
    path = save_identified(r, tmp_path / "tf.yaml")
    back = load_identified(path)
    assert back.level == 0.95 and set(back.intervals) == set(r.intervals)
    for k, iv in r.intervals.items():
        assert back.intervals[k] == iv
    assert "95% confidence intervals" in r.describe()
    text = path.read_text().replace(f"low: {r.intervals['f1'].low!r}", "low: 900.0")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    with pytest.raises(InputError, match="confidence.f1: value .* is not inside"):
        load_identified(bad)
