"""``flexgripper hinge``: the command a newcomer runs first."""

import json

import pytest

from flexgripper.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_output(capsys):
    code, out, _ = run(capsys, "hinge", "right_circular", "--radius", "0.5e-3", "--thickness",
                       "5e-5", "--width", "5e-4", "--json", "--segments", "3")
    assert code == 0
    data = json.loads(out)
    assert data["method"] == "default"
    C = data["compliance"]
    assert len(C) == 3 and all(len(r) == 3 for r in C)
    assert C[1][2] == pytest.approx(C[2][1])
    assert C[2][2] == pytest.approx(523.5, rel=0.01)      # rad/(N m), the paper's hinge
    assert len(data["segments"]) == 3
    assert data["allowed_loads"]["Mz"] > 0


def test_compare_reproduces_table_1(capsys):
    code, out, _ = run(capsys, "hinge", "right_circular", "--radius", "0.5e-3",
                       "--thickness", "5e-5", "--width", "5e-4", "--compare")
    assert code == 0
    for paper in ("-3.95%", "+4.76%", "+30.54%", "+3.98%", "+4.78%", "+3.22%", "-2.64%"):
        assert paper in out
    assert "closed_form" in out and "default" in out and "FEM convergence" not in out
    lines = out.splitlines()
    start = next(i for i, line in enumerate(lines) if line.split()[:2] == ["load", "def."])
    header = lines[start].split()
    rows = [line.split() for line in lines[start + 1:start + 8]]
    assert [r[0] for r in rows] == ["Fx", "Fy", "Mz", "Fx+Fy", "Fx+Fy", "Fy+Mz", "Fy+Mz"]
    col = header.index("default")
    assert all(abs(float(r[col].rstrip("%"))) < 2.0 for r in rows)
    # the beam models are too stiff, in every case
    col = header.index("closed_form")
    assert all(float(r[col].rstrip("%")) < -2.0 for r in rows)


def test_fem_method_shows_convergence(capsys):
    code, out, _ = run(capsys, "hinge", "leaf", "--length", "1e-3", "--thickness", "2e-4",
                       "--method", "fem")
    assert code == 0
    assert "FEM convergence" in out and "extrapolated" in out


@pytest.mark.parametrize("argv, expected", [
    (["hinge", "right_circular", "--radius", "0.5e-3"], "thickness: is required"),
    (["hinge", "right_circular", "--radius", "nan", "--thickness", "5e-5"], "radius"),
    (["hinge", "corner_filleted", "--length", "1e-4", "--radius", "1e-4", "--thickness", "1e-5"],
     "longer than the hinge"),
    (["hinge", "leaf", "--length", "1e-3", "--thickness", "1e-4", "--width", "-1"], "width"),
    (["hinge", "leaf", "--length", "1e-3", "--thickness", "1e-4", "--material", "cheese"],
     "unknown name 'cheese'"),
    (["hinge", "tabulated"], "--table"),
    (["hinge", "tabulated", "--table", "/nonexistent.csv"], "/nonexistent.csv"),
    (["hinge", "leaf", "--length", "1e-3", "--thickness", "1e-8"],
     "thickness: 1e-08 m at the neck of a 0.001 m long hinge is a slenderness of 1e+05"),
    (["hinge", "leaf", "--length", "1", "--thickness", "1e-9", "--method", "closed_form"],
     "slenderness of 1e+09; at most 10000"),                 # (it asked for 15 GB)
    (["hinge", "right_circular", "--radius", "5e-4", "--thickness", "5e-5", "--segments",
      "100000000"], "--segments: must be from 0 to 200"),
])
def test_bad_input_is_named(capsys, argv, expected):
    code, out, err = run(capsys, *argv)
    assert code == 2
    assert expected in err
    assert out == ""


def test_tabulated_from_file(tmp_path, capsys):
    f = tmp_path / "profile.csv"
    f.write_text("# x, t [m]\n0,4e-4\n2.5e-4,1.5e-4\n5e-4,5e-5\n7.5e-4,1.5e-4\n1e-3,4e-4\n")
    code, out, _ = run(capsys, "hinge", "tabulated", "--table", str(f), "--json")
    assert code == 0
    assert json.loads(out)["profile"]["type"] == "tabulated"
