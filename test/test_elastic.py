"""Elastic bodies: the FEM of each outline condensed onto its faces (Guyan + Craig-Bampton)."""

import dataclasses

import numpy as np
import pytest
import yaml

from flexgripper.errors import InputError
from flexgripper.mechanism import assemble, parse_mechanism, unit_gains
from flexgripper.mechanism import elastic
from flexgripper.mechanism.faces import body_faces
from flexgripper.mechanism import stubs
from flexgripper.mechanism.stubs import cuts
from flexgripper.paths import config_path

L, H, W = 10e-3, 0.5e-3, 0.5e-3           # the cantilever arm [m]; plate thickness


def _cantilever(**top):
    """A grounded arm clamped at x = 0, a leaf hinge on its free end face, a tip block."""
    d = {
        "name": "cantilever", "material": "aluminium", "plate_thickness": W,
        "bodies": [
            {"name": "arm", "grounded": True, "clamp": [[0.0, -H / 2], [0.0, H / 2]],
             "outline": [[0.0, -H / 2], [L, -H / 2], [L, H / 2], [0.0, H / 2]]},
            {"name": "tip", "outline": [[L + 1e-3, -1e-3], [L + 3e-3, -1e-3],
                                        [L + 3e-3, 1e-3], [L + 1e-3, 1e-3]]}],
        "hinges": [{"name": "neck", "type": "leaf", "length": 1e-3, "thickness": H,
                    "position": [L + 0.5e-3, 0.0], "direction": [1, 0],
                    "bodies": ["arm", "tip"]}],
        "actuators": [{"name": "push", "body": "tip", "point": [L + 2e-3, 1e-3],
                       "direction": [0, -1], "force_limits": [-1.0, 1.0]}],
        "outputs": [{"name": "T", "body": "tip", "point": [L + 3e-3, 0.0]}],
        "controlled_output": {"name": "T", "axis": "y"},
    }
    d.update(top)
    return parse_mechanism(d)


def _timoshenko(E, nu, L):
    """Tip compliance (Ux, Uy, theta) of a clamped plane-stress beam under (Fx, Fy, Mz)."""
    A, I = W * H, W * H ** 3 / 12.0
    G, k = E / (2.0 * (1.0 + nu)), 10.0 * (1.0 + nu) / (12.0 + 11.0 * nu)   # Cowper
    return np.array([[L / (E * A), 0.0, 0.0],
                     [0.0, L ** 3 / (3 * E * I) + L / (k * G * A), L ** 2 / (2 * E * I)],
                     [0.0, L ** 2 / (2 * E * I), L / (E * I)]])


def test_cantilever_body_matches_beam_theory():
    spec = _cantilever()
    arm = elastic.elastic_body(spec, spec.body("arm"))
    C = np.linalg.inv(arm.K[:3, :3])                      # the modes decouple (CB)
    # the arm carries the leaf's stub (as thick as the arm): its face is at the cut
    length = L + cuts(spec.hinges[0].profile)[0]
    assert arm.faces[0].centre == pytest.approx([length, 0.0], abs=1e-12)
    ref = _timoshenko(spec.material.youngs_modulus, spec.material.poisson_ratio, length)
    # bending and rotation within 0.5 % (the clamp and the rigid face hold the Poisson
    # contraction at the ends: a stiffening of order nu H / L)
    for i, j in ((1, 1), (1, 2), (2, 2), (0, 0)):
        assert C[i, j] == pytest.approx(ref[i, j], rel=5e-3), (i, j)
    assert abs(C[0, 1]) < 1e-3 * C[1, 1] and abs(C[0, 2]) < 1e-3 * C[2, 2] * length


def test_guyan_condensation_reproduces_the_direct_solve():
    spec = _cantilever()
    body = spec.body("arm")
    eb = elastic.elastic_body(spec, body)
    fem, rf, _, _ = elastic.body_fem(spec, body, body_faces(spec, body), ())
    from scipy.sparse.linalg import splu

    Kt = (rf.P.T @ fem.K @ rf.P).tocsc()
    rhs = np.zeros((Kt.shape[0], 3))
    rhs[rf.nfree:, :] = np.eye(3)
    direct = splu(Kt).solve(rhs)[rf.nfree:, :]
    C = np.linalg.inv(eb.K[:3, :3])
    scale = np.sqrt(np.outer(np.diag(direct), np.diag(direct)))   # m, rad: per entry
    assert np.all(np.abs(C - direct) <= 1e-7 * scale)
    # and the field of the condensed solve is the direct field at every node
    u_direct = rf.P @ splu(Kt).solve(rhs)
    r = np.zeros((eb.size, 3))
    r[:3] = direct
    assert np.allclose(eb.field @ r, u_direct, rtol=0, atol=1e-9 * np.abs(u_direct).max())


def test_condensed_matrices_are_symmetric_and_positive():
    spec = _cantilever()
    for b in spec.bodies:
        eb = elastic.elastic_body(spec, b)
        assert np.array_equal(eb.K, eb.K.T) and np.array_equal(eb.M, eb.M.T)
        assert np.linalg.eigvalsh(eb.M).min() > 0
        d = np.sqrt(np.diag(eb.K))
        w = np.linalg.eigvalsh(eb.K / np.outer(d, d))       # Jacobi-scaled: m and rad
        rigid = 0 if b.grounded else 3                     # a free body keeps its 3 motions
        assert np.all(w[rigid:] > 1e-9 * w.max())
        assert np.all(np.abs(w[:rigid]) < 1e-9 * w.max())
        # the mass of the condensed body is its plate's (outline and stubs), its motion
        # rigid
        if not b.grounded:
            ones = np.zeros(eb.size)
            ones[0::3][:len(eb.faces)] = 1.0                # every face moves along x
            p, t = eb.p, eb.t
            area = 0.5 * np.abs((p[0, t[1]] - p[0, t[0]]) * (p[1, t[2]] - p[1, t[0]])
                                - (p[0, t[2]] - p[0, t[0]]) * (p[1, t[1]] - p[1, t[0]])).sum()
            rho_w = spec.material.density * spec.plate_thickness
            assert ones @ eb.M @ ones == pytest.approx(rho_w * area, rel=1e-9)
            assert rho_w * area > b.mass                      # the stubs are in it


def _gripper(**top):
    d = yaml.safe_load(config_path("gripper.yaml").read_text())
    d.update(top)
    return parse_mechanism(d)


def test_stiff_bodies_give_the_rigid_model(monkeypatch):
    """The elastic model with bodies 1e4 times stiffer and no stubs (the hinges whole) is
    the rigid model (same hinges, same masses): the bodies' 3.7 % at C becomes 3.7e-6, so
    statics and the first modes agree to 1e-4."""
    rigid = assemble(_gripper(body_model="rigid"))
    build = elastic.elastic_body
    monkeypatch.setattr(stubs, "cuts", lambda profile: (0.0, 0.0))

    def stiff(*a, **k):
        eb = build(*a, **k)
        return dataclasses.replace(eb, K=eb.K * 1e4)
    monkeypatch.setattr(elastic, "elastic_body", stiff)
    model = assemble(_gripper())
    g, gr = unit_gains(model), unit_gains(rigid)
    for name in ("C", "jaw_l", "input"):
        assert np.allclose(g[name][:2], gr[name][:2], rtol=1e-4, atol=1e-4 *
                           np.abs(gr[name][:2]).max()), name
    assert np.allclose(model.frequencies[:3], rigid.frequencies[:3], rtol=1e-4)


def test_gripper_elastic_is_softer_symmetric_and_reciprocal():
    model, rigid = assemble(_gripper()), assemble(_gripper(body_model="rigid"))
    g, gr = unit_gains(model), unit_gains(rigid)
    # the bodies add compliance (a few per cent at C) and lower every mode
    assert 1.01 < g["C"][0, 0] / gr["C"][0, 0] < 1.08
    assert np.all(model.frequencies[:3] < rigid.frequencies[:3])
    # the two jaws mirror each other about x = 0
    assert g["jaw_l"][0, 0] == pytest.approx(-g["C"][0, 0], rel=1e-3)
    assert g["jaw_l"][1, 0] == pytest.approx(g["C"][1, 0], rel=1e-3)
    # Maxwell-Betti: C's x under a unit input force = the input's motion under a unit
    # x-force at C (the force enters through the output map's transpose)
    Kinv = np.linalg.inv(model.K)
    b, c = model.input_matrix[:, 0], model.outputs["C"][0]
    assert c @ Kinv @ b == pytest.approx(b @ Kinv @ c, rel=1e-9)


def test_body_modes_converge_from_above():
    """Craig-Bampton is a Ritz reduction: more fixed-interface modes can only lower the
    frequencies, and they converge."""
    f = [assemble(_gripper(body_modes_below=cut)).frequencies[:4]
         for cut in (10e3, 40e3, 160e3)]
    assert np.all(f[1] <= f[0] * (1 + 1e-12)) and np.all(f[2] <= f[1] * (1 + 1e-12))
    assert np.all(np.abs(f[2][:2] / f[1][:2] - 1) < 2e-3)


def test_body_mesh_converges(monkeypatch):
    gains = []
    for div in (12, 24, 48):
        monkeypatch.setattr(elastic, "MESH_DIVISIONS", div)
        gains.append(unit_gains(assemble(_gripper()))["C"][0, 0])
    # each halving of the elements changes C's gain by less than 0.05 %
    assert abs(gains[1] / gains[0] - 1) < 5e-4 and abs(gains[2] / gains[1] - 1) < 5e-4


def test_a_hinge_off_the_edge_is_refused_with_names():
    d = yaml.safe_load(config_path("gripper.yaml").read_text())
    d["hinges"][2]["position"] = [1.15e-3, 1.715e-3]      # face 50 um beyond the wing
    with pytest.raises(InputError) as e:
        parse_mechanism(d)
    text = str(e.value)
    assert "link_r" in text and "shuttle" in text and "body_model" in text
    d["body_model"] = "rigid"
    parse_mechanism(d)                                     # rigid plates take it


def test_the_bodies_are_the_same_whatever_was_solved_before(monkeypatch):
    """A body's fixed-interface modes (ARPACK, shift-invert) start from a fixed vector: the
    gripper assembled twice with the cache off, an unrelated eigsh between them (whose draw
    advances ARPACK's own generator), is the same to the bit. Two processes that solve it
    at once (the ROS nodes on an empty cache) then hold one model, and a recording
    re-simulates exactly: they differed by 2e-8 in the first mode before."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import eigsh

    from flexgripper.mechanism import load_model

    monkeypatch.setenv("FLEXGRIPPER_CACHE", "off")
    a = load_model(config_path("gripper.yaml"))
    eigsh(sp.diags(np.arange(1.0, 200.0)).tocsc(), k=3, sigma=0.0)
    b = load_model(config_path("gripper.yaml"))
    for name in ("K", "M", "frequencies"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
