"""``flexgripper validate``: the rigid and elastic models against the whole-plate FEM.

The FEM of the gripper is solved once for the module (levels 1 and 2, cached in the test
session's private cache), so the other runs of the command reread it."""

import contextlib
import io
import json
from dataclasses import replace

import numpy as np
import pytest

from flexgripper.cli import main
from flexgripper.fem2d import whole
from flexgripper.mechanism import assemble, load_mechanism, unit_gains
from flexgripper.paths import config_path
from flexgripper.validation import BOUNDS

LEVELS = (1, 2)
PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def spec():
    return load_mechanism(config_path("gripper.yaml"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The JSON document of one run with --plot, and the folder of its PNGs."""
    folder = tmp_path_factory.mktemp("plots") / "new"
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(["validate", "gripper", "--levels", "1,2", "--json", "--plot", str(folder)])
    assert code == 0, err.getvalue()
    return json.loads(out.getvalue()), folder


def test_three_columns_and_their_differences(report):
    """Every figure of the brief is a row, each percent is (model - FEM) / FEM."""
    doc, _ = report
    assert doc["columns"] == ["rigid", "elastic", "fem"] and doc["levels"] == list(LEVELS)
    rows = {r["key"]: r for r in doc["figures"]}
    for key in ("C.ux/piezo", "C.uy/piezo", "jaw_l.ux/piezo", "input/piezo", "stiffness/piezo",
                "amplification/piezo", "yield_force.pivot_r/piezo", "stress.lever_r/piezo",
                "f1", "share1", "f4", "share4"):
        assert key in rows, key
    assert "f5" not in rows                       # --modes 4
    for r in rows.values():
        for col in ("rigid", "elastic"):
            if r[col] is None:                    # a rigid body has no stress
                assert col == "rigid" and r["key"].startswith("stress.")
                continue
            assert r[f"{col}_vs_fem_percent"] == pytest.approx(
                100 * (r[col] - r["fem"]) / r["fem"], rel=1e-12)
    assert rows["input.ux/piezo"]["round_off"] and not rows["C.ux/piezo"]["round_off"]


def test_rigid_column_is_the_rigid_model(report, spec):
    doc, _ = report
    rows = {r["key"]: r for r in doc["figures"]}
    model = assemble(replace(spec, body_model="rigid"))
    for name, g in unit_gains(model).items():
        assert rows[f"{name}.ux/piezo"]["rigid"] == pytest.approx(g[0, 0], rel=1e-12, abs=1e-18)
        assert rows[f"{name}.uy/piezo"]["rigid"] == pytest.approx(g[1, 0], rel=1e-12, abs=1e-18)
    b = model.input_matrix[:, 0]
    assert rows["input/piezo"]["rigid"] == pytest.approx(b @ np.linalg.solve(model.K, b))
    assert rows["f1"]["rigid"] == pytest.approx(model.frequencies[0])


def test_fem_column_is_the_finest_level(report, spec):
    doc, _ = report
    conv = whole.converged(spec, LEVELS)                  # from the cache
    figures = conv.finest.figures()
    for r in doc["figures"]:
        if r["key"].startswith("share"):
            expected = conv.finest.modal_share[int(r["key"][5:]) - 1]
        else:
            expected = figures[r["key"]]
        assert r["fem"] == pytest.approx(expected, rel=1e-12), r["key"]
        if r["key"] in conv.change:
            assert r["fem_change_percent"] == pytest.approx(100 * conv.change[r["key"]])
    assert [h["elements"] for h in doc["history"]] == [h.elements for h in conv.history]
    assert doc["history"][0]["figures"]["f1"] == pytest.approx(conv.history[0].frequencies[0])


def test_bounds_as_stated(report, spec):
    """0.5 % on C x, C y, input, amplification, f1, f2; 3 % on f3; 2 % on each hinge's
    first-yield force; each verdict is the error against its limit."""
    doc, _ = report
    rows = {r["key"]: r for r in doc["figures"]}
    limits = {"C.ux/piezo": 0.5, "C.uy/piezo": 0.5, "input/piezo": 0.5,
              "amplification/piezo": 0.5, "f1": 0.5, "f2": 0.5, "f3": 3.0}
    limits.update({f"yield_force.{h.name}/piezo": 2.0 for h in spec.hinges})
    assert {b["figure"]: b["limit_percent"] for b in doc["bounds"]} == pytest.approx(limits)
    assert len(BOUNDS) == 8
    for b in doc["bounds"]:
        r = rows[b["figure"]]
        error = 100 * abs(r["elastic"] - r["fem"]) / abs(r["fem"])
        assert b["error_percent"] == pytest.approx(error, rel=1e-9)
        assert b["passed"] == (error <= b["limit_percent"])
    assert doc["passed"] == all(b["passed"] for b in doc["bounds"])


def test_plots_are_pngs_of_the_finest_level(report, spec):
    from flexgripper.fem2d.fields import whole_fields

    _, folder = report
    for name in ("displacement.png", "stress.png", "modes.png"):
        assert (folder / name).read_bytes()[:8] == PNG, name
    # the fields are the cached level's solution again: the same mesh and loads
    fields, level = whole_fields(spec, 1, modes=3), whole.solve_whole(spec, 1)
    np.testing.assert_allclose(fields.outputs["C"], level.outputs["C"], rtol=1e-9)
    np.testing.assert_allclose(fields.frequencies, level.frequencies[:3], rtol=1e-9)
    assert fields.p.shape[1] == fields.u.shape[1] == fields.von_mises.shape[0]
    assert fields.t.shape == (3, level.elements)


def test_text_report_and_strict(report, capsys):
    doc, _ = report
    code, out, _ = run(capsys, "validate", "gripper", "--levels", "1,2", "--modes", "3")
    assert code == 0
    for text in ("rigid/FEM %", "elast/FEM %", "FEM chg %", "C x (controlled)", "FEM convergence",
                 "not a strength figure", "first-yield force, pivot_r", "acceptance bounds"):
        assert text in out, text
    verdicts = [ln for ln in out.splitlines() if ln.endswith(("PASS", "FAIL"))]
    assert len(verdicts) == len(doc["bounds"]) + 1
    code, _, _ = run(capsys, "validate", "gripper", "--levels", "1,2", "--strict")
    assert code == (0 if doc["passed"] else 1)


@pytest.mark.parametrize("argv, expected", [
    (["nowhere.yaml"], "nowhere.yaml: no such file"),
    (["{bad}"], "is not on body 'shuttle''s outline"),
    (["gripper", "--levels", "0"], "--levels 0: each level must be > 0"),
    (["gripper", "--levels", "1,x"], "--levels 1,x: 'x' is not a number"),
    (["gripper", "--levels", "2,1"], "--levels 2,1: must increase"),
    (["gripper", "--modes", "0"], "--modes: must be from 1 to 50, got 0"),
])
def test_bad_input_before_any_work(tmp_path, capsys, monkeypatch, argv, expected):
    """One message naming the option or the file, and no model or FEM started."""
    import flexgripper.mechanism as mechanism

    def refuse(*args, **kwargs):
        raise AssertionError("bad input reached the models")
    monkeypatch.setattr(mechanism, "assemble", refuse)
    monkeypatch.setattr(whole, "converged", refuse)
    bad = tmp_path / "bad.yaml"
    bad.write_text(config_path("gripper.yaml").read_text().replace(
        "point: [0.0, 0.3e-3], direction", "point: [0.0, 0.35e-3], direction"))
    code, out, err = run(capsys, "validate", *[a.format(bad=bad) for a in argv])
    assert code == 2 and expected in err and out == "", err


def test_a_mode_count_that_is_not_a_number(capsys):
    """argparse's own message, which names the option."""
    with pytest.raises(SystemExit) as exc:
        main(["validate", "gripper", "--modes", "x"])
    assert exc.value.code == 2 and "--modes" in capsys.readouterr().err


def test_refinement_goes_on_while_a_bounded_figure_moves():
    """One more level while C, the input, a frequency or (at a tenth of its 2 % bound) a
    first-yield force changed too much over the last one; a body's stress never asks."""
    from types import SimpleNamespace

    from flexgripper.cli.validate import _unsettled
    from flexgripper.mechanism import load_mechanism

    spec = load_mechanism(config_path("gripper.yaml"))

    def conv(**change):
        return SimpleNamespace(finest=SimpleNamespace(actuators=("piezo",)),
                               change={k.replace("__", "/").replace("_dot_", "."): v
                                       for k, v in change.items()})
    assert _unsettled(conv(C_dot_ux__piezo=5e-4, f1=2e-4), spec) is None
    assert _unsettled(conv(C_dot_ux__piezo=2e-3, f1=2e-4), spec)[0] == "C.ux/piezo"
    assert _unsettled(conv(f2=1.5e-3), spec)[0] == "f2"
    assert _unsettled(conv(yield_force_dot_pivot_r__piezo=1.5e-3), spec) is None
    assert _unsettled(conv(yield_force_dot_pivot_r__piezo=2.5e-3), spec) is not None
    assert _unsettled(conv(stress_dot_shuttle__piezo=0.3), spec) is None
