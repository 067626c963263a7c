"""``flexgripper run``: the main job without ROS."""

import json

import pytest

from flexgripper.cli import main
from flexgripper.recording import BagReader


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_open_loop_step_is_recorded(tmp_path, capsys):
    bag = tmp_path / "step"
    png = tmp_path / "step.png"
    code, out, _ = run(capsys, "run", "--open-loop", "--force-step", "0.05", "--duration",
                       "0.3", "--record", bag, "--plot", png, "--json")
    assert code == 0
    r = json.loads(out)
    m = r["metrics"]
    assert m["target"] == pytest.approx(0.05 * 7.188e-4, rel=0.01)
    assert abs(m["steady_state_error"]) < 1.0            # percent: it settles on the statics
    assert m["overshoot"] > 30                          # open loop, 1 % damping
    assert r["real_time_factor"] > 1
    assert png.read_bytes()[:4] == b"\x89PNG"
    s = BagReader(bag).summary()
    assert s.topics["/gripper/point_c"].count == 301
    assert not s.truncated


def test_open_loop_force_beyond_the_actuator_limit_is_saturated(capsys):
    code, out, _ = run(capsys, "run", "--open-loop", "--force-step", "100", "--duration",
                       "0.02", "--no-record", "--json")
    assert code == 0
    r = json.loads(out)
    assert r["force_step"] == [100.0] and 0 < r["applied"][0] < 100
    assert r["static_target"] == pytest.approx(r["applied"][0] * 7.188e-4, rel=0.01)
    code, out, _ = run(capsys, "run", "--open-loop", "--force-step", "100", "--duration",
                       "0.02", "--no-record")
    assert code == 0 and f"step to {r['applied']} N" in out
    assert "requested [100.0] N: saturated to the actuator limits" in out
    code, out, _ = run(capsys, "run", "--open-loop", "--force-step", "0.05", "--duration",
                       "0.02", "--no-record")
    assert code == 0 and "saturated" not in out


def test_existing_bag_is_not_overwritten(tmp_path, capsys):
    bag = tmp_path / "b"
    assert run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag)[0] == 0
    before = sorted(p.name for p in bag.iterdir())
    code, _, err = run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag)
    assert code == 2 and "--overwrite" in err
    assert sorted(p.name for p in bag.iterdir()) == before
    assert run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag,
               "--overwrite")[0] == 0
    # a refused run does not replace the bag, even with --overwrite
    kept = {p.name: p.read_bytes() for p in bag.iterdir()}
    code, _, err = run(capsys, "run", "--open-loop", "--force-step", "0.1", "0.2",
                       "--record", bag, "--overwrite")
    assert code == 2 and "--force-step: the mechanism has 1 actuator(s), got 2" in err
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == kept


@pytest.mark.parametrize("argv, expected", [
    (["--open-loop", "--force-step", "1", "2"], "--force-step: the mechanism has 1"),
    (["--open-loop", "--step-time", "5"], "--step-time"),
    (["--open-loop", "--duration", "-1"], "duration"),
    (["--open-loop", "--mechanism", "none.yaml"], "none.yaml: no such file"),
    (["--rate", "0"], "--rate: must be a rate in [10, 20000] Hz, got 0"),
    (["--rate", "nan"], "--rate: must be a rate"),
    (["--open-loop", "--force-step", "nan"], "--force-step: forces must be finite"),
    (["--plot", "/tmp"], "--plot /tmp: is a folder; name a file (.png)"),
    (["--plot", "/tmp/run.jpg"], "--plot /tmp/run.jpg: name a .png file"),
    (["--plot", "/no/such/folder/x.png"], "the folder /no/such/folder does not exist"),
    (["--duration", "inf"], "--duration: must be a finite time > 0"),
    (["--duration", "1e6"], "--duration: 1e+06 s at 1000 Hz is 1e+09 samples; at most"),
    (["--setpoints", "0.01:0"], "--setpoints[0]: 0 m is the setpoint already in force"),
    (["--setpoints", "0.01:2e-5", "0.02:2e-5"], "--setpoints[1]: 2e-05 m is the setpoint"),
    # where nothing can be written even as root: the probe file says so before the run
    (["--max-samples", "nan", "--no-record"], "--max-samples: must be a count > 0"),
    (["--setpoints", "0.01:2e-5", "--duration", "0.0115"], "--duration: must reach 3 control"),
    (["--setpoints", "0.01:1e-5", "0.01:2e-5"], "--setpoints[1]: 0.01 s is not after the step"),
    (["--setpoints", "0.01:1e-5", "0.011:2e-5"], "less than 3 control periods (0.003 s)"),
    (["--plot", "/proc/x.png", "--no-record"], "--plot /proc/x.png: cannot write in the "
                                              "folder /proc"),
    (["--record", "/proc/bag"], "--record /proc/bag: cannot write in the folder /proc"),
    (["--record", __file__], "is a file; name a folder"),
    (["--record", __file__ + "/bag"], "is a file, not a folder"),
])
def test_bad_run_arguments(capsys, argv, expected):
    code, _, err = run(capsys, "run", *argv)
    assert code == 2 and expected in err


@pytest.mark.parametrize("sig", ["SIGTERM", "SIGINT"])
def test_a_signal_finishes_the_bag_and_prints_the_report_so_far(tmp_path, sig):
    """SIGTERM (or Ctrl-C) mid-run: exit 130 without a traceback, the report of what ran,
    and a complete bag (its summary written) up to the interruption."""
    import signal
    import subprocess
    import sys
    import time

    from flexgripper.recording import BagReader

    bag = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "flexgripper", "run", "--duration", "600",
                             "--setpoints", "0.01:2e-5", "--no-pid", "--record", str(bag)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (bag / "metadata.yaml").exists():
        time.sleep(0.05)
    time.sleep(1.5)                                   # into the run
    proc.send_signal(getattr(signal, sig))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "interrupted at simulated t" in err
    assert "0.0 ->  20.0" in out                      # the step that ran is reported
    reader = BagReader(bag)
    summary = reader.summary()
    assert not reader.truncated and summary.topics["/gripper/point_c"].count > 100


def test_the_default_closed_loop_run(tmp_path, capsys):
    """``flexgripper run`` as the README gives it: the designed controller meets its spec on
    the published samples and between them, beats the plain PID, and the bag, its plot and
    the report agree with the physics (the force at rest for each setpoint)."""
    from flexgripper.mechanism import load_model, unit_gains
    from flexgripper.paths import config_path

    bag, png = tmp_path / "run", tmp_path / "run.png"
    code, out, _ = run(capsys, "run", "--record", bag, "--plot", png, "--json")
    assert code == 0
    r = json.loads(out)
    model = load_model(config_path("gripper.yaml"))
    gain = unit_gains(model)["C"][0]                      # m per N at rest, along x
    d, pid = r["designed"], r["pid"]
    for s in d["steps"]:
        assert not s["refused"]
        m, c = s["sampled"], s["continuous"]
        assert m["overshoot"] < 2 and m["settling_time"] < 0.01          # the spec
        assert c["overshoot"] >= m["overshoot"]          # between samples sees more, not less
        assert c["overshoot"] < 2 and abs(m["steady_state_error"]) < 0.1
        # to hold the setpoint the actuator pushes at least its static force
        assert s["peak_force"] >= abs(s["to"]) / gain[0] * (1 - 1e-3)
    assert d["peak_force"] == max(s["peak_force"] for s in d["steps"])
    # the default sensor, closed on as it is: the resolution at rest, beside the sensor's
    # own noise (its resolution: the noise over its bandwidth and its ADC's counts)
    from flexgripper.sensing import reading_rms

    res = d["resolution"]
    sensor = model.spec.sensors.displacement
    rms = reading_rms(sensor.noise_density, sensor.bandwidth, sensor.range, sensor.adc_bits)
    assert res["samples"] >= 60 and d["estimator"]["kind"] == "none"
    assert res["measured_rms"] == pytest.approx(rms, rel=0.3)
    # the loop (67 Hz) passes less of the noise to point C than the sensor reads (500 Hz)
    assert 0 < res["rms_about_mean"] < 0.7 * res["measured_rms"]
    assert 0 < d["peak_stress_ratio_continuous"] < 1 and not d["yielded"]
    assert max(s["sampled"]["overshoot"] for s in pid["steps"]) > \
        20 * max(s["sampled"]["overshoot"] for s in d["steps"])
    assert png.read_bytes()[:4] == b"\x89PNG" and r["plot"] == str(png)
    s = BagReader(bag).summary()
    n = s.topics["/gripper/point_c"].count
    assert n == round(r["duration"] * r["publish_rate"]) + 1
    assert s.topics["/gripper/force_command"].count == n
    assert d["messages"]["/gripper/point_c"] == n


def test_simulate_a_step_rings_at_the_first_mode_and_settles_on_the_statics(tmp_path,
                                                                              capsys):
    """``flexgripper simulate``: a force step on a lightly damped mechanism overshoots by
    exp(-zeta pi / sqrt(1 - zeta^2)) of the first mode, rings at its damped frequency and
    settles on the static solution."""
    import math

    import numpy as np

    from flexgripper.mechanism import load_model, unit_gains
    from flexgripper.paths import config_path

    csv = tmp_path / "step.csv"
    code, out, _ = run(capsys, "simulate", "gripper", "--force-step", "0.05", "--duration",
                       "0.3", "-o", csv)
    assert code == 0 and "wrote" in out
    data = np.genfromtxt(csv, delimiter=",", names=True)
    model = load_model(config_path("gripper.yaml"))
    static = 0.05 * unit_gains(model)["C"][0][0]
    t, x = data["time"], data["C_x"]
    assert t[-1] == pytest.approx(0.3) and np.all(data["force_piezo"] == 0.05)
    assert x[-1] == pytest.approx(static, rel=1e-4)
    z, f = model.damping_ratios[0], model.frequencies[0]
    expected = 100 * math.exp(-z * math.pi / math.sqrt(1 - z * z))
    assert 100 * (x.max() / static - 1) == pytest.approx(expected, rel=0.02)
    first = t < 0.05                                      # zero crossings of the ringing
    e = x[first] - static
    cross = t[first][1:][np.diff(np.sign(e)) != 0]
    period = 2 * np.median(np.diff(cross))
    assert 1 / period == pytest.approx(f * math.sqrt(1 - z * z), rel=0.02)


def test_the_kalman_estimator_makes_the_main_job_finer_at_rest(capsys):
    """--estimator kalman: the same steps within the spec, and point C at rest several
    times steadier than the sensor reads it (the filter's predicted error beside it)."""
    code, out, _ = run(capsys, "run", "--no-record", "--no-pid", "--json", "--estimator",
                       "kalman")
    assert code == 0
    d = json.loads(out)["designed"]
    for s in d["steps"]:
        m = s["sampled"]
        assert m["overshoot"] < 2 and m["settling_time"] < 0.01
        assert abs(m["steady_state_error"]) < 0.1
    res, est = d["resolution"], d["estimator"]
    assert est["kind"] == "kalman" and est["worst_spectral_radius"] < 0.999
    assert res["rms_about_mean"] < 0.15 * res["measured_rms"]
    assert est["estimate_rms"] < 0.15 * est["measurement_rms"]
    code, out, _ = run(capsys, "run", "--no-record", "--no-pid", "--estimator", "kalman")
    line = next(x for x in out.splitlines() if "at rest (" in x)
    assert f"point C {res['rms_about_mean'] * 1e9:.2f} nm RMS about its mean" in line
    assert f"Kalman estimator: predicted {est['estimate_rms'] * 1e9:.2f} nm" in line


def test_a_long_run_plots_its_steps_and_the_whole_run(tmp_path, capsys):
    """A run much longer than its setpoint changes: the plot zooms on the steps (from the
    samples kept in their windows) and adds the whole run below (its pictures), and the
    step metrics are those of the same step in a short run."""
    import struct

    png = tmp_path / "long.png"
    argv = ["run", "--setpoints", "0.01:2e-5", "--no-pid", "--no-record", "--json",
            "--ideal"]   # the exact device: the same step whatever follows it
    code, out, _ = run(capsys, *argv, "--duration", "0.6", "--plot", png)
    assert code == 0
    long = json.loads(out)["designed"]["steps"][0]
    code, out, _ = run(capsys, *argv, "--duration", "0.06")
    short = json.loads(out)["designed"]["steps"][0]
    for k in ("rise_time", "overshoot", "settling_time"):
        # (abs: an overshoot of 0 % is 1e-13 % in one and 0 in the other)
        assert long["sampled"][k] == pytest.approx(short["sampled"][k], rel=1e-9, abs=1e-12)
        assert long["continuous"][k] == pytest.approx(short["continuous"][k], rel=1e-9,
                                                      abs=1e-12)
    head = png.read_bytes()[:24]
    assert head[:4] == b"\x89PNG"
    width, height = struct.unpack(">II", head[16:24])
    assert height > 1.0 * width                         # three panels (two: 840 x 1120)


def test_a_signal_after_the_run_waits_for_the_report(tmp_path, capsys, monkeypatch):
    """A signal during the re-simulation between samples (after the run itself) is held:
    the report and the plot are written whole, then the command exits 130 and says so."""
    import os
    import signal

    from flexgripper.analysis import resim
    from flexgripper.cli import main

    finish = resim.BetweenSamples.finish

    def finish_with_a_signal(self, *a, **k):
        os.kill(os.getpid(), signal.SIGINT)          # Ctrl-C while re-simulating
        return finish(self, *a, **k)

    monkeypatch.setattr(resim.BetweenSamples, "finish", finish_with_a_signal)
    monkeypatch.chdir(tmp_path)                      # the default bag goes to ./runs
    png = tmp_path / "run.png"
    code = main(["run", "--no-pid", "--duration", "0.05", "--setpoints", "0.01:2e-5",
                 "--plot", str(png)])
    out, err = capsys.readouterr()
    assert code == 130 and "interrupted after the runs" in err and "Traceback" not in err
    assert "0.0 ->  20.0" in out and png.stat().st_size > 10_000
    bag, = (tmp_path / "runs").iterdir()             # the run's bag, closed (lock gone)
    assert (bag / "metadata.yaml").is_file()


def test_a_pid_design_from_the_controller_file_is_reported(tmp_path, capsys):
    """design: pid in --controller-params runs, and the report says a PID has no robust
    prediction (its figures were formatted as the designed controller's: a traceback)."""
    from flexgripper.paths import config_path

    params = tmp_path / "controller.yaml"
    text = config_path("controller.yaml").read_text()
    params.write_text("\n".join(
        line.split("design:")[0] + "design: pid" if line.strip().startswith("design:")
        else line for line in text.splitlines()))
    code, out, _ = run(capsys, "run", "--no-record", "--no-pid", "--controller-params",
                       params, "--setpoints", "0.01:2e-5", "--duration", "0.03")
    assert code == 0
    assert "controller (design: pid, from the controller parameters)" in out
    assert "not checked over the uncertainty set" in out


def test_json_output_is_strict_json(capsys):
    """Every command's --json goes through one writer: NaN and inf become null (Python's
    NaN and Infinity are not JSON, and other readers refuse them)."""
    import json

    import numpy as np

    from flexgripper.cli.jsonout import print_json

    print_json({"rms": float("nan"), "peaks": [np.inf, np.float32(2.5)], "n": np.int64(3)})

    def refuse(constant):
        raise AssertionError(f"{constant} in the JSON")
    assert json.loads(capsys.readouterr().out, parse_constant=refuse) == {
        "rms": None, "peaks": [None, 2.5], "n": 3}


def test_setpoints_three_control_periods_apart_are_taken(capsys):
    """3 periods apart is enough for a step's metrics, whatever the floats' rounding
    (0.013 - 0.01 < 0.003)."""
    code, out, err = run(capsys, "run", "--no-record", "--no-pid", "--setpoints", "0.01:2e-5",
                         "0.013:4e-5", "--duration", "0.016")
    assert code == 0, err
