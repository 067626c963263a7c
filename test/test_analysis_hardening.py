"""Bad or extreme input to the analysis, identification, design and run: refused by name
before the work, or answered with finite figures that say what they are."""

import json
import math
import time

import numpy as np
import pytest

from flexgripper import msgs as m
from flexgripper.cli import main
from flexgripper.errors import InputError
from flexgripper.recording import BagWriter

T0 = 1_700_000_000_000_000_000          # [ns] a recorder's wall clock
YEAR_NS = 365 * 86400 * 10 ** 9


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def write_bag(path, n=200, stamp_of=None, commands=((5, 0.05),), metadata=None,
              point=True):
    """point C every ms (stamped by ``stamp_of(k)``, default the log time) and force
    commands (sample index, force) logged half a period after their sample."""
    stamp_of = stamp_of or (lambda k: T0 + k * 1_000_000)
    with BagWriter(path, metadata=metadata or {}) as bag:
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
        forces = dict(commands)
        for k in range(n if point or forces else 0):
            log = T0 + k * 1_000_000 + 30_000
            if k in forces:
                bag.write("/gripper/force_command", m.Float64MultiArray(data=[forces[k]]),
                          log + 500_000)
            if point:
                msg = m.PoseStamped()
                msg.header.frame_id = "gripper_base"
                m.time_from_ns(stamp_of(k), msg.header.stamp)
                msg.pose.position.x = 7.5e-5 + (1e-6 if k > 5 else 0.0)
                bag.write("/gripper/point_c", msg, log)


# ------------------------------------------------------- 1: force commands of 1e300 N

def _saturating_run(bag, big):
    """Ideal sensors and actuators; a square wave of commands 0 / ``big`` N every 5 ms."""
    from flexgripper.standalone import Standalone, sim_parameters

    params = sim_parameters(overrides={"sensors": "ideal", "actuators": "ideal"})
    with Standalone(params=params, record=bag) as s:
        for i in range(12):
            s.command_at(0.005 * i + 0.001, [big if i % 2 else 0.0])
        s.run(0.06)
    return s.model


def test_commands_of_1e300_newton_are_identified_as_the_device_saturated_them(tmp_path, capsys):
    from flexgripper.control.compare import compare_with_model
    from flexgripper.control.era import identify
    from flexgripper.control.recorded import load_recording

    model = _saturating_run(tmp_path / "huge", 1e300)
    _saturating_run(tmp_path / "limit", float(model.force_limits[0, 1]))
    huge, limit = load_recording(tmp_path / "huge"), load_recording(tmp_path / "limit")
    hi = model.force_limits[0, 1]
    assert huge.u.max() == hi                       # the applied force, not the request
    np.testing.assert_array_equal(huge.u, limit.u)
    assert "6 command(s) on /gripper/force_command beyond the actuator's limits" in \
        huge.provenance["saturation"]
    r = identify(huge, 2, frequency_hint=[float(model.frequencies[0])])
    c = compare_with_model(r, model)
    assert abs(c.dc_gain_error) < 1e-2 and abs(c.first_mode.frequency_error) < 1e-3
    code, out, err = run_cli(capsys, "identify", tmp_path / "huge")
    assert code == 0 and "Traceback" not in err
    assert "note: 6 command(s) on /gripper/force_command beyond the actuator's limits " \
           "[0, 0.5] N: taken as the device applied them, saturated" in out
    code, out, err = run_cli(capsys, "analyze", tmp_path / "huge", "--identify",
                             "--resimulate", "--json")
    assert code == 0
    a = json.loads(out)
    assert a["resimulation"]["fit_nrmse_percent"] > 99.99
    code, out, err = run_cli(capsys, "analyze", tmp_path / "huge")
    (line,) = [x for x in out.splitlines() if x.startswith("  force ")]
    assert code == 0 and "RMS -- (the squares pass a float's range) N, peak 1e+300 N" in line


def test_commands_too_large_to_fit_without_a_mechanism_are_refused_by_name(tmp_path, capsys):
    from flexgripper.control.recorded import load_recording

    write_bag(tmp_path / "run", commands=((5, 0.05), (50, 1e300), (60, 1e300)))
    with pytest.raises(InputError) as exc:
        load_recording(tmp_path / "run")
    text = str(exc.value)
    assert f"/gripper/force_command: the command logged at {T0 + 50_530_000} ns asks for " \
           f"1e+300 N (2 command(s) beyond" in text
    assert "holds no mechanism in its run metadata" in text
    code, _, err = run_cli(capsys, "identify", tmp_path / "run")
    assert code == 2 and "asks for 1e+300" in err and "Traceback" not in err


# ------------------------------------------------------------------ 2: a slow device

@pytest.mark.parametrize("rate", [1, 2, 5, 10, 20])
def test_an_open_loop_step_on_a_slow_device_is_refused_before_the_run(tmp_path, capsys, rate):
    params = tmp_path / "sim.yaml"
    params.write_text(f"/**/gripper_sim:\n  ros__parameters:\n    publish_rate: {rate}\n")
    bag = tmp_path / "bag"
    t0 = time.perf_counter()
    code, out, err = run_cli(capsys, "run", "--open-loop", "--params", params, "--record",
                             bag)
    assert code == 2 and time.perf_counter() - t0 < 20
    assert f"publish_rate: {rate:g} Hz gives" in err
    assert "the step's metrics need at least 3" in err and "step metrics:" not in err
    assert not bag.exists()                   # refused before a bag was begun
    need = float(err.split("lengthen --duration to at least ")[1].split(" s")[0])
    code, out, err = run_cli(capsys, "run", "--open-loop", "--params", params, "--duration",
                             need, "--no-record", "--json")
    assert code == 0, err
    r = json.loads(out)
    assert r["metrics"]["final"] == pytest.approx(r["static_target"], rel=0.05)


def test_the_rate_a_slow_device_is_told_to_raise_to_is_enough():
    from flexgripper.cli.run_open import _rate_for, _samples_in

    for start, end in ((0.0125, 0.05), (0.005, 0.1), (0.001, 0.004), (0.3, 0.4003)):
        rate = _rate_for(start, end)
        assert min(_samples_in(r, start, end) for r in range(rate, rate + 500)) >= 3


# --------------------------------------------------------- 3: a long settling time

def _plant():
    from flexgripper.control.identified import load_identified
    from flexgripper.paths import config_path

    return load_identified(config_path("identified_tf.yaml")).tf


def _reference_tap_by_tap(plant, Ts, n, sub=16):
    """The shaping FIR as the least squares of one response per tap."""
    from scipy.optimize import nnls
    from scipy.signal import lfilter

    from flexgripper.control.controller import _min_jerk
    from flexgripper.control.plants import discretize

    b, a = discretize(plant, Ts)
    bf, af = discretize(plant, Ts / sub)
    steps = n + len(a) + 5
    t = np.arange(steps * sub) / (sub * n)
    cols = []
    for j in range(n):
        e = np.zeros(n)
        e[j] = 1.0
        u = np.cumsum(np.r_[np.convolve(a, e), np.zeros(steps)])[:steps] / b.sum()
        cols.append(lfilter(bf, af, np.repeat(u, sub)))
    A = np.array(cols).T
    w = 1e3 * max(1.0, np.abs(A).max())
    M, _ = nnls(np.vstack([A, w * np.ones(n)]), np.r_[_min_jerk(np.clip(t, 0, 1)), w])
    return M / M.sum()


def test_the_shaping_of_a_long_move_is_fitted_quickly(monkeypatch):
    import scipy.optimize

    from flexgripper.control.controller import _reference

    plant = _plant()
    np.testing.assert_array_equal(_reference(plant, 1e-3, 40),
                                  _reference_tap_by_tap(plant, 1e-3, 40))
    shapes, nnls = [], scipy.optimize.nnls

    def recorded(A, b, **kw):
        shapes.append(A.shape)
        return nnls(A, b, **kw)
    monkeypatch.setattr(scipy.optimize, "nnls", recorded)
    t0 = time.perf_counter()
    M = _reference(plant, 1e-3, 700)       # a 0.7 s move at 1 kHz (minutes, tap by tap)
    assert time.perf_counter() - t0 < 20
    # the non-negative least squares, whose cost grows with the cube of its unknowns, has
    # 175 of them (blocks of 4 taps), on their triangular factor: not 700 on 11000 rows
    assert shapes == [(175, 175)]
    assert M.size == 700 and M.min() >= 0 and M.sum() == pytest.approx(1.0, abs=1e-12)
    move = np.cumsum(M)                    # the sampled reference follows a minimum jerk
    x = np.arange(1, 701) / 700
    assert np.abs(move - (10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5)).max() < 0.02


def test_a_design_for_one_second_of_settling_is_fast_and_predicts_it():
    from flexgripper.control.controller import design_controller

    t0 = time.perf_counter()
    d = design_controller(_plant(), 1e-3, 0.0, 0.5, settling_time=1.0, use_cache=False)
    assert time.perf_counter() - t0 < 60
    assert 0.5 < d.report["predicted_settling_time"] <= 1.0   # not the 50 ms window's end
    assert d.report["predicted_overshoot_percent"] < 1.0


# ----------------------------------------------------------- 4: a step of 1e-300 m

def test_a_setpoint_step_below_round_off_is_refused_and_below_a_count_noted(capsys):
    t0 = time.perf_counter()
    code, out, err = run_cli(capsys, "run", "--setpoints", "0.01:1e-300", "--no-record",
                             "--no-pid")
    assert code == 2 and time.perf_counter() - t0 < 20 and out == ""
    assert "--setpoints[0]: a step of 1e-300 m (from 0 to 1e-300 m) is too small to " \
           "measure: below 1e-12 m its figures are round-off" in err
    code, out, err = run_cli(capsys, "run", "--setpoints", "0.01:2e-5",
                             "0.03:2.0000000001e-5", "--no-record", "--no-pid", "--ideal")
    assert code == 2 and "--setpoints[1]: a step of 1e-15 m (from 2e-05 to " \
                         "2.0000000001e-05 m)" in err
    # a step below one count of the sensor the loop closes on runs, with a note
    code, out, err = run_cli(capsys, "run", "--setpoints", "0.01:5e-9", "--duration", "0.06",
                             "--no-record", "--no-pid", "--json")
    assert code == 0
    assert "note: --setpoints[0]: a step of 5e-09 m is below one count of the displacement " \
           "sensor the loop closes on (7.63e-09 m, 16 bits over 0.0005 m)" in err


def test_a_recorded_step_of_1e_300_is_said_too_small_and_figures_stay_short(tmp_path, capsys):
    from conftest import closed_loop_run

    from flexgripper.cli.analyze import _step_line

    closed_loop_run(tmp_path / "run", [(0.01, 1e-300)], 0.04)
    code, out, _ = run_cli(capsys, "analyze", tmp_path / "run")
    assert code == 0
    (line,) = [x for x in out.splitlines() if "0.0100 |" in x]
    assert "too small to measure: a step of 1e-300, below 1e-12 (m or rad)" in line
    assert max(len(x) for x in out.splitlines()) < 300
    code, out, _ = run_cli(capsys, "analyze", tmp_path / "run", "--json")
    (step,) = json.loads(out)["steps"]
    assert "overshoot" not in step and step["note"].startswith("too small to measure")
    row = {"from": 0.0, "to": 1e-9, "time": 0.01, "rise_time": 1e-3,
           "overshoot": 1.2e10, "settling_time": None, "steady_state_error": -3.4e12}
    assert _step_line(row) == ("      0.000 ->     0.001     0.0100 |     1.00   1.2e+10%"
                               "         --   -3.4e+12%")


def test_run_report_formats_huge_percentages_in_their_column():
    from flexgripper.cli.run_report import _pct, _um

    assert _pct(0.4, 8, 2) == "    0.40%" and _pct(1.3e302, 8, 2) == "1.3e+302%"
    assert _pct(-1.0583e301, 8, 4) == "-1.06e+301%"
    assert _um(2e-5) == "20.0" and _um(1e-11) == "1e-05" and _um(0.0) == "0.0"


# ---------------------------------------------------------- 5: nothing to analyse

def test_a_bag_without_messages_is_refused_naming_it_and_the_topics(tmp_path, capsys):
    from flexgripper.standalone import Standalone

    with BagWriter(tmp_path / "empty", metadata={}) as bag:
        bag.add_topic("/gripper/point_c", m.PoseStamped, "sensor_data")
        bag.add_topic("/gripper/force_command", m.Float64MultiArray, "reliable")
    code, out, err = run_cli(capsys, "analyze", tmp_path / "empty")
    assert code == 2 and out == ""
    assert f"{tmp_path / 'empty'}: nothing to analyse: /gripper/point_c, " \
           ".../point_c_measured, /gripper/force_command hold no message (the recording " \
           "holds 0 message(s) in all)" in err
    Standalone(record=tmp_path / "at_once").close()      # stopped before it ran
    code, out, err = run_cli(capsys, "analyze", tmp_path / "at_once")
    assert code == 2 and "nothing to analyse: /gripper/point_c, /gripper/point_c_measured, " \
                         "/gripper/force_command hold no message" in err
    assert "1 message(s) in all: /gripper/device_description 1" in err


def test_a_bag_lacking_optional_topics_is_still_analysed(tmp_path, capsys):
    write_bag(tmp_path / "points", commands=())          # point C alone
    code, out, err = run_cli(capsys, "analyze", tmp_path / "points", "--json")
    assert code == 0, err
    a = json.loads(out)
    assert a["timing"]["point_c_samples"] == 200
    assert a["timing"]["period_mean"] == pytest.approx(1e-3)
    write_bag(tmp_path / "commands", point=False)         # the commands alone
    code, out, err = run_cli(capsys, "analyze", tmp_path / "commands")
    assert code == 0 and "force actuator_0: 1 commands" in out


# --------------------------------------------------------------- 6: corrupt stamps

@pytest.mark.parametrize("name, stamp_of, why", [
    ("back", lambda k: T0 + k * 1_000_000 - (50_000_000 if k >= 100 else 0),
     f"the clock runs back 49 ms at sample 100, stamp {T0 + 50_000_000} ns"),
    ("years", lambda k: T0 + k * 1_000_000 + (3 * YEAR_NS if k >= 100 else 0),
     f"the clock jumps 2.998 years ahead at sample 100, stamp {T0 + 100_000_000 + 3 * YEAR_NS}"
     f" ns, while the recorder's moves 1 ms"),
    ("still", lambda k: 0,
     "they do not advance: sample 1 has the stamp of the one before, 0 ns"),
])
def test_corrupt_stamps_make_the_timing_say_why_not_figures(tmp_path, capsys, name, stamp_of,
                                                            why):
    write_bag(tmp_path / name, stamp_of=stamp_of)
    code, out, _ = run_cli(capsys, "analyze", tmp_path / name)
    assert code == 0
    (line,) = [x for x in out.splitlines() if x.startswith("timing:")]
    assert line == ("timing: 200 point-C samples; their header stamps are not usable, so no "
                    f"period, jitter or gap figures: {why}; arrival jitter 0 us RMS "
                    "(log times)")
    assert "sample intervals" not in out
    code, out, _ = run_cli(capsys, "analyze", tmp_path / name, "--json")
    t = json.loads(out)["timing"]
    assert t["stamps_problem"] == why
    assert all(t[k] is None for k in ("period_mean", "period_min", "period_max",
                                      "period_jitter_std", "period_quantiles", "gaps"))
    # the times stay on the stamps past a jump ahead, and the report says so
    assert t["sample_clock"].startswith("header stamps, with the jump" if name == "years"
                                        else "log times")


def test_sound_stamps_keep_their_timing_figures(tmp_path, capsys):
    write_bag(tmp_path / "good")
    code, out, _ = run_cli(capsys, "analyze", tmp_path / "good", "--json")
    t = json.loads(out)["timing"]
    assert code == 0 and t.get("stamps_problem") is None
    assert t["period_mean"] == pytest.approx(1e-3) and t["gaps"] == 0
    assert math.isfinite(t["period_jitter_std"])
