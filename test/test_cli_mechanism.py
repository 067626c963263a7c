"""``flexgripper static | modes | draw | export`` on the two example mechanisms."""

import json

import numpy as np
import pytest

from flexgripper.cli import main
from flexgripper.mechanism import load_model
from flexgripper.paths import config_path


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize("name", ["gripper", "fourbar"])
def test_static_json(capsys, name):
    code, out, _ = run(capsys, "static", name, "--json")
    assert code == 0
    s = json.loads(out)
    ctrl = s["controlled_output"]["name"]
    assert s["per_newton"] is True
    assert s["gain"][ctrl]["ux"][0] > 0
    y = s["yield_force"][0]
    code, out, _ = run(capsys, "static", name, "--force", y["force"], "--json")
    at_yield = json.loads(out)
    assert max(h["stress_ratio"] for h in at_yield["hinges"].values()) == pytest.approx(1.0)


def test_static_text_and_modes(capsys):
    code, out, _ = run(capsys, "static", config_path("gripper.yaml"), "--force", "0.1")
    assert code == 0 and "yield force of piezo" in out and "pivot_r" in out
    code, out, _ = run(capsys, "modes", "gripper", "--count", "3", "--json")
    modes = json.loads(out)["modes"]
    assert len(modes) == 3 and modes[0]["frequency"] < modes[1]["frequency"]
    assert modes[0]["participation"] > 0.99


def test_draw_and_export(tmp_path, capsys):
    png = tmp_path / "g.png"
    assert run(capsys, "draw", "gripper", "-o", png, "--force", "0.1")[0] == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    npz = tmp_path / "g.npz"
    assert run(capsys, "export", "gripper", "-o", npz)[0] == 0
    data = np.load(npz)
    model = load_model(config_path("gripper.yaml"))
    np.testing.assert_array_equal(data["K"], model.K)
    assert list(data["dof_names"]) == list(model.dof_names)
    assert "C.x" in list(data["output_names"])
    # anyone can check the static gain with their own tools
    i = list(data["output_names"]).index("C.x")
    gain = data["output_matrix"][i] @ np.linalg.solve(data["K"], data["input_matrix"][:, 0])
    assert gain == pytest.approx(7.188e-4, rel=0.01)


@pytest.mark.parametrize("argv, expected", [
    (["static", "nowhere.yaml"], "nowhere.yaml: no such file"),
    (["static", "gripper", "--force", "1", "2"], "--force: the mechanism has 1 actuator"),
    (["static", "gripper", "--force", "nan"], "--force: must be finite"),
    (["modes", "gripper", "--count", "0"], "count: must be >= 1"),
    (["simulate", "gripper", "--force-step", "0.05", "--max-memory", "nan"],
     "--max-memory: must be a finite size > 0"),
    (["simulate", "gripper", "--force-step", "0.05", "--duration", "100", "--dt", "1e-6"],
     "1e+08 steps would keep 107 GB of outputs"),
])
def test_bad_input(capsys, argv, expected):
    code, out, err = run(capsys, *argv)
    assert code == 2 and expected in err


def test_files_whose_cost_would_explode_are_refused_up_front(tmp_path, capsys):
    """Not UTF-8, far too large, or far too many segments: one message naming the file and
    the field, before any work."""
    from flexgripper.validate import MAX_SEGMENTS, MAX_YAML_BYTES

    latin = tmp_path / "latin1.yaml"
    latin.write_bytes("name: gr\xe9ifer\n".encode("latin-1"))
    big = tmp_path / "big.yaml"
    big.write_text("# padding\n" * (MAX_YAML_BYTES // 10 + 1))
    text = config_path("gripper.yaml").read_text()
    seg = tmp_path / "seg.yaml"
    seg.write_text(text.replace("\nsegments: 4", "\nsegments: 100000"))
    assert "\nsegments: 100000" in seg.read_text()
    for path, expected in ((latin, "is not UTF-8 text (byte 8 is 0xe9)"),
                           (big, "a mechanism or parameter file is a few kB"),
                           (seg, f"segments: must be a whole number from 1 to {MAX_SEGMENTS}")):
        code, _, err = run(capsys, "static", str(path))
        assert code == 2 and str(path) in err and expected in err, err


@pytest.mark.parametrize("argv, expected", [
    (["draw", "gripper", "-o", "{tmp}"], "is a folder; name a file (.png)"),
    (["draw", "gripper", "-o", "{tmp}/no/such/x.png"], "no/such does not exist"),
    (["export", "gripper", "-o", "{tmp}/model.txt"], "name a .npz file"),
    (["simulate", "gripper", "--force-step", "0.05", "--plot", "{tmp}/x.jpg"],
     "name a .png file"),
    (["simulate", "gripper", "--force-step", "0.05", "-o", "{tmp}/x.png"], "name a .csv file"),
    (["identify", "gripper", "-o", "{tmp}/no/tf.yaml"], "does not exist"),
])
def test_output_paths_are_checked_before_any_work(tmp_path, capsys, argv, expected):
    code, out, err = run(capsys, *[a.format(tmp=tmp_path) for a in argv])
    assert code == 2 and expected in err and out == "", err
