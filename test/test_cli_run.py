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
    assert m["target"] == pytest.approx(0.05 * 6.93e-4, rel=0.01)
    assert abs(m["steady_state_error"]) < 1.0            # percent: it settles on the statics
    assert m["overshoot"] > 30                          # open loop, 1 % damping
    assert r["real_time_factor"] > 1
    assert png.read_bytes()[:4] == b"\x89PNG"
    s = BagReader(bag).summary()
    assert s.topics["/gripper/point_c"].count == 301
    assert not s.truncated


def test_existing_bag_is_not_overwritten(tmp_path, capsys):
    bag = tmp_path / "b"
    assert run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag)[0] == 0
    before = sorted(p.name for p in bag.iterdir())
    code, _, err = run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag)
    assert code == 2 and "--overwrite" in err
    assert sorted(p.name for p in bag.iterdir()) == before
    assert run(capsys, "run", "--open-loop", "--duration", "0.01", "--record", bag,
               "--overwrite")[0] == 0


@pytest.mark.parametrize("argv, expected", [
    (["--open-loop", "--force-step", "1", "2"], "--force-step: the mechanism has 1"),
    (["--open-loop", "--step-time", "5"], "--step-time"),
    (["--open-loop", "--duration", "-1"], "duration"),
    (["--open-loop", "--mechanism", "none.yaml"], "none.yaml: no such file"),
    (["--rate", "0"], "--rate: must be a rate in [10, 20000] Hz, got 0"),
    (["--rate", "nan"], "--rate: must be a rate"),
    (["--open-loop", "--force-step", "nan"], "--force-step: forces must be finite"),
    (["--plot", "/tmp"], "--plot /tmp: name a .png file"),
    (["--plot", "/no/such/folder/x.png"], "the folder /no/such/folder does not exist"),
    (["--duration", "inf"], "--duration: must be a finite time > 0"),
    (["--setpoints", "0.01:0"], "--setpoints[0]: 0 m is the setpoint already in force"),
    (["--setpoints", "0.01:2e-5", "0.02:2e-5"], "--setpoints[1]: 2e-05 m is the setpoint"),
])
def test_bad_run_arguments(capsys, argv, expected):
    code, _, err = run(capsys, "run", *argv)
    assert code == 2 and expected in err
