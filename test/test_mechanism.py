"""The assembled mechanism: exact cases, identities, convergence, the paper's gripper."""

import copy

import numpy as np
import pytest
import yaml

from flexgripper.errors import InputError
from flexgripper.hinge import hinge_model, profiles as P
from flexgripper.materials import material
from flexgripper.mechanism import (assemble, load_model, modal_table, parse_mechanism,
                                   static_response, unit_gains, yield_forces)
from flexgripper.mechanism.assembly import _segment_mass
from flexgripper.mechanism.geometry import polygon_properties, rigid_transfer, rotation
from flexgripper.paths import config_path

AL = material("aluminium")


def fourbar_data():
    return yaml.safe_load(config_path("fourbar.yaml").read_text())


def gripper_data():
    return yaml.safe_load(config_path("gripper.yaml").read_text())


def single_hinge(direction=(0.6, 0.8), segments=4, method="default", mass_model="consistent"):
    """Ground -- one corner-filleted hinge -- a body; output at the hinge's free end."""
    d = np.array(direction) / np.hypot(*direction)
    n = np.array([-d[1], d[0]])
    l = 0.97e-3
    start = np.array([1e-3, 2e-3])
    end = start + l * d
    sq = lambda c, a: [list(c + a * (sx * d + sy * n)) for sx, sy in  # noqa: E731
                       ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    data = {
        "name": "one_hinge", "material": "aluminium", "plate_thickness": 0.5e-3,
        "hinge_method": method, "segments": segments, "mass_model": mass_model,
        "bodies": [{"name": "ground", "grounded": True, "outline": sq(start - 1e-3 * d, 1e-3)},
                   {"name": "body", "outline": sq(end + 1e-3 * d, 1e-3)}],
        "hinges": [{"name": "h", "type": "corner_filleted", "length": l, "radius": 0.1e-3,
                    "thickness": 0.1e-3, "position": list(start + 0.5 * l * d),
                    "direction": list(d), "bodies": ["ground", "body"]}],
        "actuators": [{"name": "f", "body": "body", "point": list(end), "direction": list(d),
                       "force_limits": [-1, 1]}],
        "outputs": [{"name": "tip", "body": "body", "point": list(end)}],
        "body_model": "rigid",     # the hinge alone: the rigid plates add nothing
    }
    return data, d


@pytest.mark.parametrize("segments", [1, 3, 8])
def test_single_grounded_hinge_is_the_hinge(segments):
    data, d = single_hinge(segments=segments)
    model = assemble(parse_mechanism(data))
    out = model.outputs["tip"]
    flex = out @ np.linalg.solve(model.K, out.T)      # tip motion per unit tip load
    R = rotation(d)
    C = hinge_model(P.corner_filleted(0.97e-3, 0.1e-3, 0.1e-3), 0.5e-3, AL).compliance
    np.testing.assert_allclose(R @ flex @ R.T, C, rtol=1e-9, atol=1e-9 * np.abs(C).max())


def test_fourbar_matches_the_chain_of_hinge_compliances():
    """Platform on two legs, each leg two hinges in series: K_platform = sum J^T C_leg^-1 J."""
    model = load_model(config_path("fourbar.yaml"))
    C = hinge_model(P.right_circular(0.5e-3, 0.05e-3), 0.5e-3, AL).compliance
    R = rotation([0, 1])
    Cg = R.T @ C @ R
    P_ref = np.array([0.0, 10.5e-3])
    Kp = np.zeros((3, 3))
    for x in (-5e-3, 5e-3):
        top = (x, 10e-3)
        Ctop = sum(rigid_transfer((x, ye), top) @ Cg @ rigid_transfer((x, ye), top).T
                   for ye in (2e-3, 10e-3))
        J = rigid_transfer(P_ref, top)
        Kp += J.T @ np.linalg.inv(Ctop) @ J
    expected = np.linalg.solve(Kp, [1.0, 0.0, 0.0])
    got = unit_gains(model)["P"][:, 0]
    np.testing.assert_allclose(got[[0, 2]], expected[[0, 2]], rtol=1e-8)
    assert abs(got[1]) < 1e-12 * abs(got[0])            # no vertical motion, by symmetry
    # the textbook parallelogram: stiffness 4 k_theta / L^2 with L the hinge spacing
    k_approx = 4.0 / C[2, 2] / 8e-3 ** 2
    assert 1.0 / got[0] == pytest.approx(k_approx, rel=5e-3)
    # parasitic tilt from the legs' axial compliance (one leg stretched, one compressed)
    assert got[2] < 0 and abs(got[2]) * 5e-3 < 1e-2 * got[0]


def test_matrices_symmetric_and_definite():
    for model in (load_model(config_path("gripper.yaml")), load_model(config_path("fourbar.yaml"))):
        for A in (model.M, model.K, model.B):
            np.testing.assert_allclose(A, A.T, rtol=0, atol=1e-14 * np.abs(A).max())
        assert np.linalg.eigvalsh(model.K).min() > 0
        assert np.linalg.eigvalsh(model.M).min() > 0
        assert np.linalg.eigvalsh(model.B).min() > -1e-12 * np.abs(model.B).max()


def test_maxwell_betti_between_two_actuators():
    """Force on the jaw -> shuttle motion equals force at the shuttle -> jaw motion (elastic
    bodies: each force acts through a face of its body, the motion is that point's)."""
    data = gripper_data()
    data["actuators"] = [
        {"name": "at_jaw", "body": "lever_r", "point": [0.075e-3, 9.4e-3], "direction": [1, 0],
         "force_limits": [-1, 1]},
        {"name": "at_input", "body": "shuttle", "point": [0.0, 0.3e-3], "direction": [0, 1],
         "force_limits": [-1, 1]}]
    data["outputs"].append({"name": "jaw_face", "body": "lever_r", "point": [0.075e-3, 9.4e-3]})
    model = assemble(parse_mechanism(data))
    g = unit_gains(model)
    jaw_x_by_input = g["jaw_face"][0, 1]
    input_y_by_jaw = g["input"][1, 0]
    assert jaw_x_by_input == pytest.approx(input_y_by_jaw, rel=1e-10)
    assert abs(jaw_x_by_input) > 1e-5


def test_statics_do_not_depend_on_segments_and_modes_converge():
    data = gripper_data()
    gains, freqs = [], []
    for n in (1, 2, 4, 8, 16):
        d = copy.deepcopy(data)
        d["segments"] = n
        model = assemble(parse_mechanism(d))
        gains.append(unit_gains(model)["C"][:, 0])
        freqs.append(model.frequencies[:2])
    for g in gains[1:]:
        np.testing.assert_allclose(g, gains[0], rtol=1e-9)
    f = np.array(freqs)
    err = np.abs(f / f[-1] - 1)
    assert err[2, 0] < 1e-3 and err[3, 0] < 2e-4     # first mode: converged with 4-8 segments
    assert err[3].max() < err[1].max()


def test_lumped_and_consistent_masses_agree_when_refined():
    d = gripper_data()
    d["segments"] = 12
    f = []
    for mm in ("consistent", "lumped"):
        d["mass_model"] = mm
        f.append(assemble(parse_mechanism(d)).frequencies[:2])
    np.testing.assert_allclose(f[0], f[1], rtol=2e-3)


def test_consistent_segment_mass_moves_rigidly_with_the_segment():
    """Translation gives the segment's mass; rotation about its start, I_c + m d^2."""
    from flexgripper.hinge import beam
    prof = P.leaf(1e-3, 0.1e-3)
    ints = beam.shape_integrals(prof, 0.5e-3, 2700.0, [0.0, 1e-3])[0]
    m6 = _segment_mass(ints, lumped=False)
    m = 2700.0 * 0.5e-3 * 1e-3 * 0.1e-3
    tx = np.array([1, 0, 0, 1, 0, 0.0])
    assert tx @ m6 @ tx == pytest.approx(m, rel=1e-12)
    rot = np.array([0, 0, 1, 0, 1e-3, 1.0])        # rotation about node a by 1 rad
    I_a = m * (1e-3 ** 2 / 3 + 0.1e-3 ** 2 / 12)
    assert rot @ m6 @ rot == pytest.approx(I_a, rel=1e-12)


def test_damping():
    model = load_model(config_path("gripper.yaml"))
    z = model.damping_ratios
    assert z[0] == pytest.approx(0.01, rel=1e-12) and z[1] == pytest.approx(0.01, rel=1e-12)
    w = model.omegas
    a, b = model.damping_info["alpha"], model.damping_info["beta"]
    np.testing.assert_allclose(z, a / (2 * w) + b * w / 2, rtol=1e-12)      # eq. 6
    np.testing.assert_allclose(model.B, a * model.M + b * model.K, rtol=1e-12)  # eq. 5
    d = gripper_data()
    d["damping"] = {"model": "modal", "ratios": [0.02, 0.005]}
    m2 = assemble(parse_mechanism(d))
    Phi = m2.modes
    D = Phi.T @ m2.B @ Phi
    expected = 2 * np.r_[0.02, np.full(m2.ndof - 1, 0.005)] * m2.omegas
    np.testing.assert_allclose(np.diag(D), expected, rtol=1e-7)
    assert np.abs(D - np.diag(np.diag(D))).max() < 1e-7 * np.abs(D).max()


def test_the_paper_gripper_works_as_a_gripper():
    model = load_model(config_path("gripper.yaml"))
    g = unit_gains(model)
    (fy, hinge), = yield_forces(model)
    stroke = g["C"][0, 0] * fy
    assert 20e-6 < stroke < 1e-3                     # tens of um at C within the elastic limit
    assert g["jaw_l"][0, 0] == pytest.approx(-g["C"][0, 0], rel=1e-9)   # symmetric jaws
    assert g["C"][0, 0] / g["input"][1, 0] > 5         # the lever amplifies
    r = static_response(model, [fy])
    assert r.max_stress_ratio == pytest.approx(1.0, rel=1e-9)
    assert hinge.startswith("pivot")
    assert 100 < model.frequencies[0] < 5000
    rows = modal_table(model, 3)
    assert rows[0].participation > 0.99              # the first mode is the gripping mode
    assert abs(rows[1].participation) < 1e-6         # the second is antisymmetric
    assert sum(r.participation for r in modal_table(model, model.ndof)) == pytest.approx(1.0)


def test_polygon_properties():
    a, c, J = polygon_properties([[0, 0], [2, 0], [2, 1], [0, 1]])
    assert a == pytest.approx(2.0) and c == pytest.approx([1.0, 0.5])
    assert J == pytest.approx(2.0 * (4 + 1) / 12)
    a2, c2, J2 = polygon_properties([[0, 1], [2, 1], [2, 0], [0, 0]])   # clockwise
    assert (a2, J2) == pytest.approx((a, J)) and c2 == pytest.approx(c)


BAD = [
    (lambda d: d["hinges"][0].update(thickness=-1), "hinges[0].thickness: must be > 0"),
    (lambda d: d["actuators"][0].update(body="lever_x"), "actuators[0].body: no body named 'lever_x'"),
    (lambda d: d["hinges"][2].update(position=[1.0e-3, 3.5e-3]), "hinges[2].position: the hinge's"),
    (lambda d: d["hinges"][1].update(bodies=["base", "nothing"]), "hinges[1].bodies[1]: no body"),
    (lambda d: d.update(plate_thickness="thin"), "plate_thickness: must be a number"),
    (lambda d: d["bodies"][1].update(outline=[[0, 0], [1, 1]]), "bodies[1].outline"),
    (lambda d: d["bodies"][0].update(grounded=False), "no body is grounded"),
    (lambda d: d.update(damping={"model": "rayleigh", "ratios": [0.01]}), "damping.ratios"),
    (lambda d: d.update(colour="red"), "colour: is not a mechanism field"),
    (lambda d: d["actuators"][0].update(force_limits=[1, 0]), "force_limits: min must be below"),
    (lambda d: d["hinges"][0].update(type="hyperbolic"), "hinges[0].type"),
    (lambda d: d["hinges"][3].update(radius=0.6e-3), "hinges[3].radius"),
    # millimetres where metres belong, or a coordinate whose products overflow
    (lambda d: d["bodies"][1].update(outline=[[0, 0], [25, 0], [25, 5]]),
     "bodies[1].outline: coordinates must lie within 1 m of the origin (SI: metres), got 25"),
    (lambda d: d["outputs"][0].update(point=[1e300, 0.0]), "outputs[0].point: coordinates"),
]


# input the fuzzer found crashing, hanging or simulating to nan: each refused by its field
_CUSTOM = {"youngs_modulus": 70e9, "poisson_ratio": 0.3, "density": 2700.0,
           "yield_strength": 2e8}
BAD_FOUND_BY_FUZZING = [
    (lambda d: d["jaws"][0].update(output=["C"]), "jaws[0].output: must be the name of an output"),
    (lambda d: d["sensors"]["strain_gauges"][0].update(bridge=["half"]),
     "sensors.strain_gauges[0].bridge: must be one of"),
    (lambda d: d["sensors"]["strain_gauges"][0].update(bridge={"a": 1}),
     "sensors.strain_gauges[0].bridge: must be one of"),
    (lambda d: d.update(material={"name": [1], **_CUSTOM}), "material: name: must be a non-empty"),
    (lambda d: d.update(damping={"model": "modal", "ratios": []}), "damping.ratios: must be"),
    (lambda d: d.update(damping={"model": "modal", "ratios": 1e300}),
     "damping.ratios[0]: must be a damping ratio from 0 to 10"),
    (lambda d: d.update(damping={"model": "rayleigh", "ratios": [0.01, 11]}),
     "damping.ratios[1]: must be a damping ratio"),
    (lambda d: d.update(damping={"model": "rayleigh", "ratios": [0.01, 0.01],
                                 "frequencies": [1e-300, 2e-300]}),
     "damping.frequencies[0]: must be a frequency from"),
    (lambda d: d.update(damping={"model": "rayleigh", "ratios": [0.01, 0.01],
                                 "frequencies": [1e3, 1e3 * (1 + 1e-12)]}),
     "damping.frequencies: must be two different frequencies"),
    (lambda d: d.update(plate_thickness=1e300), "plate_thickness: must be a plate thickness"),
    (lambda d: d.update(plate_thickness=1e-300), "plate_thickness: must be a plate thickness"),
    (lambda d: d.update(plate_thickness=10), "plate_thickness: must be a plate thickness"),
    (lambda d: d.update(body_modes_below=1e300), "body_modes_below: must be a frequency from"),
    (lambda d: d.update(body_modes_below=1e9), "body_modes_below: must be a frequency from"),
    (lambda d: d.update(name=[1, 2]), "name: must be a non-empty string, got a list"),
    (lambda d: d.update(name=""), "name: must be a non-empty string, got an empty string"),
    (lambda d: d.update(name=None), "name: must be a non-empty string, got null"),
    (lambda d: d.update(description={"a": 1}), "description: must be a string, got a mapping"),
    (lambda d: d["bodies"][0].update(name=[[1] * 3] * 3), "bodies[0].name: must be a non-empty "
                                                          "name, got a list"),
]


@pytest.mark.parametrize("edit, message", BAD + BAD_FOUND_BY_FUZZING)
def test_bad_mechanisms_name_the_field(edit, message):
    d = gripper_data()
    edit(d)
    with pytest.raises(InputError) as err:
        parse_mechanism(d, source_path="config/gripper.yaml")
    assert message in str(err.value)
    assert "config/gripper.yaml" in str(err.value)


def test_every_problem_reported_at_once():
    d = gripper_data()
    d["hinges"][0]["thickness"] = 0
    d["actuators"][0]["body"] = "lever_x"
    d["outputs"][0]["point"] = [0, float("nan")]
    with pytest.raises(InputError) as err:
        parse_mechanism(d)
    assert len(err.value.problems) == 3


def test_unconnected_body_and_bad_files(tmp_path):
    d = gripper_data()
    d["hinges"] = [h for h in d["hinges"] if h["name"] not in ("pivot_r", "link_r")]
    with pytest.raises(InputError, match="'lever_r' is not connected to a grounded body"):
        parse_mechanism(d)
    bad = tmp_path / "bad.yaml"
    bad.write_text("bodies: [\n  - name: x\n")
    with pytest.raises(InputError, match="bad.yaml: not valid YAML at line"):
        load_model(bad)
    with pytest.raises(InputError, match="cannot read"):
        load_model(tmp_path / "missing.yaml")
    (tmp_path / "empty.yaml").write_text("")
    with pytest.raises(InputError, match="empty"):
        load_model(tmp_path / "empty.yaml")


def test_a_free_motion_is_refused():
    from flexgripper.mechanism.assembly import _check_stiff
    K = np.diag([1.0, 1.0, 0.0])
    with pytest.raises(InputError, match="a mechanism, not a structure"):
        _check_stiff(K, ["a.x", "a.y", "a.theta"])


@pytest.mark.parametrize("edit", [
    lambda d: d.update(plate_thickness=1e-6), lambda d: d.update(plate_thickness=0.1),
    lambda d: d.update(body_modes_below=1e6),
    lambda d: d.update(damping={"model": "modal", "ratios": [0.0, 10]}),
    lambda d: d.update(damping={"model": "rayleigh", "ratios": [0.01, 0.02],
                                "frequencies": [0.01, 1e8]})])
def test_the_ends_of_the_ranges_are_accepted(edit):
    d = gripper_data()
    edit(d)
    parse_mechanism(d)


@pytest.mark.parametrize("frequencies", [[0.01, 0.02], [5e7, 1e8]])
def test_a_rayleigh_fit_far_from_the_modes_is_refused(frequencies):
    """In range, but the fit damps the first mode (hundreds of Hz) hundreds of times critically."""
    d = gripper_data()
    d["damping"] = {"model": "rayleigh", "ratios": [0.01, 0.01], "frequencies": frequencies}
    d["body_model"] = "rigid"
    with pytest.raises(InputError) as err:
        assemble(parse_mechanism(d, source_path="config/gripper.yaml"))
    assert "config/gripper.yaml: damping.frequencies:" in str(err.value)
    assert "damp the first mode" in str(err.value)


def test_an_alias_expanded_name_is_refused_by_its_type(tmp_path):
    """A few hundred bytes of YAML aliases expand to 10^6 items; printing them was a hang."""
    levels = ["&l0 [" + ", ".join(["x"] * 10) + "]"]
    levels += [f"&l{i} [" + ", ".join([f"*l{i - 1}"] * 10) + "]" for i in range(1, 6)]
    text = config_path("gripper.yaml").read_text()
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text(text.replace("name: paper_gripper", f"name: [{', '.join(levels)}]"))
    with pytest.raises(InputError) as err:
        load_model(bomb)
    assert str(err.value) == f"{bomb}: name: must be a non-empty string, got a list"


def test_files_are_read_to_at_most_the_limit_whatever_their_kind(tmp_path, monkeypatch):
    import os
    from pathlib import Path
    from flexgripper import validate
    from flexgripper.mechanism import load_mechanism

    with pytest.raises(InputError, match="is a folder: name a YAML file"):
        load_model(tmp_path)
    with pytest.raises(InputError, match="/dev/zero: is 1.0 MB or more"):
        load_model("/dev/zero")                     # (st_size 0: it was read to the end)
    r, w = os.pipe()                                # a shell's <(...): read as a file
    os.write(w, config_path("gripper.yaml").read_bytes())
    os.close(w)
    try:
        assert load_mechanism(f"/dev/fd/{r}").name == "paper_gripper"
    finally:
        os.close(r)
    # the limit holds whatever st_size says (0 for /proc files)
    monkeypatch.setattr(validate, "MAX_YAML_BYTES", 64)
    small = tmp_path / "big.yaml"
    small.write_text("# padding\n" * 7)
    with pytest.raises(InputError, match="big.yaml: is 0.0 MB or more; a mechanism"):
        load_model(small)
    status = Path("/proc/self/status")
    if status.exists() and status.stat().st_size == 0:
        with pytest.raises(InputError, match="a mechanism or parameter file is a few kB"):
            load_model(status)


def test_a_hinge_too_slender_is_named_in_its_file():
    """The slenderness bound (hinge.model) is reported under the hinge's entry and file."""
    from flexgripper.mechanism.assembly import assemble

    d = gripper_data()
    d["hinge_method"] = "closed_form"
    d["hinges"][0]["thickness"] = 5e-8                  # 1 mm long at its neck's 50 nm
    with pytest.raises(InputError) as err:
        assemble(parse_mechanism(d, source_path="config/gripper.yaml"))
    assert err.value.where == "config/gripper.yaml"
    assert err.value.problems[0].startswith("hinges[0] (pivot_r): thickness: 5e-08 m")


def test_numbers_as_names_and_an_empty_description_are_taken():
    """name: 2024, a material named 7075 and a bare description: are plain text."""
    d = gripper_data()
    d.update(name=2024, description=None)
    spec = parse_mechanism(d, source_path="config/gripper.yaml")
    assert spec.name == "2024" and spec.description == ""
