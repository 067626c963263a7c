"""The FEM of the whole one-piece outline (fem2d.outline, fem2d.whole).

A straight leaf between two blocks against beam theory (with the compliance of its two fused
roots), Maxwell-Betti between two actuators, the hinge polygon against its faces and its
profile, and the paper's gripper: converged between the two finest levels run here, and
close to the assembled elastic model (whose hinge ends are rigid faces)."""

import math

import numpy as np
import pytest

from flexgripper.fem2d import outline, whole
from flexgripper.mechanism.description import load_mechanism, parse_mechanism
from flexgripper.paths import config_path

E, NU, W = 70e9, 0.35, 0.5e-3                 # aluminium, plate [m]
L, T, B = 1e-3, 50e-6, 2e-3                   # leaf length, thickness; block side [m]


def cantilever():
    """base (clamped at its far edge) - leaf - block; 'bend' pushes the block's top edge
    down B/4 beyond the leaf's end, 'pull' pushes its far edge back B/4 below the axis."""
    return parse_mechanism(dict(
        name="cantilever", material="aluminium", plate_thickness=W, plane="stress",
        bodies=[dict(name="base", grounded=True,
                     outline=[[-B, -B / 2], [0, -B / 2], [0, B / 2], [-B, B / 2]],
                     clamp=[[-B, -B / 2], [-B, B / 2]]),
                dict(name="block",
                     outline=[[L, -B / 2], [L + B, -B / 2], [L + B, B / 2], [L, B / 2]])],
        hinges=[dict(name="leaf", type="leaf", length=L, thickness=T, position=[L / 2, 0],
                     direction=[1, 0], bodies=["base", "block"])],
        actuators=[dict(name="bend", body="block", point=[L + B / 4, B / 2],
                        direction=[0, -1], force_limits=[-1, 1]),
                   dict(name="pull", body="block", point=[L + B, -B / 4],
                        direction=[-1, 0], force_limits=[-1, 1])],
        outputs=[dict(name="at_bend", body="block", point=[L + B / 4, B / 2]),
                 dict(name="at_pull", body="block", point=[L + B, -B / 4])],
        controlled_output=dict(name="at_bend", axis="y")))


@pytest.fixture(scope="module")
def leaf():
    return whole.solve_whole(cantilever(), 2)


@pytest.fixture(scope="module")
def gripper():
    return load_mechanism(config_path("gripper.yaml"))


def test_leaf_bends_as_a_beam_with_elastic_roots(leaf):
    # Euler-Bernoulli and Timoshenko shear for the leaf, the blocks rigid; each fused root
    # adds a rotation 16.67 M / (pi E w t^2) (O'Donnell 1960, a beam built into an elastic
    # support): about 5 % here, which rigid-faced hinge ends leave out
    e = B / 4
    EI = E * W * T ** 3 / 12
    beam = (L ** 3 / 3 + e * L ** 2) / EI + e * e * L / EI + L / (5 / 6 * E / (2 + 2 * NU) * W * T)
    roots = 16.67 / math.pi / (E * W * T ** 2) * ((L + e) ** 2 + e ** 2)
    got = leaf.compliance[0, 0]
    assert got == pytest.approx(beam + roots, rel=0.015)
    assert got > beam * 1.03
    # the peak stress, away from the sharp root corner, is the beam's 6 M / (w t^2) there
    x, y = leaf.peak_at["leaf"][0]
    assert abs(y) == pytest.approx(T / 2, rel=1e-9)
    assert leaf.stress["leaf"][0] == pytest.approx(6 * (L + e - x) / (W * T ** 2), rel=0.03)
    assert leaf.yield_force["leaf"][0] == pytest.approx(276e6 / leaf.stress["leaf"][0])


def test_maxwell_betti_between_two_actuators(leaf):
    C = leaf.compliance
    assert abs(C[0, 1] - C[1, 0]) < 1e-9 * abs(C).max()
    assert abs(C[0, 1]) > 0.1 * math.sqrt(C[0, 0] * C[1, 1])        # they do couple
    # the output at each actuator's point, along its direction, under the other actuator
    bend_under_pull = -leaf.outputs["at_bend"][1, 1]
    pull_under_bend = -leaf.outputs["at_pull"][0, 0]
    assert bend_under_pull == pytest.approx(pull_under_bend, rel=1e-6)
    assert bend_under_pull == pytest.approx(C[0, 1], rel=1e-6)
    assert leaf.gain[0] == pytest.approx(-C[0, 0], rel=1e-6)
    assert leaf.amplification[0] == pytest.approx(-1.0, rel=1e-6)


def test_hinge_polygon_meets_its_faces_and_follows_its_profile(gripper):
    size = outline.SizeField(gripper, 1)
    for h in gripper.hinges:
        faces = outline.hinge_end_faces(gripper, h)
        poly = outline.hinge_polygon(h, faces, size)
        k = len(poly) // 2
        ends = {tuple(poly[i]) for i in (0, k - 1, k, 2 * k - 1)}
        assert ends == {tuple(q) for f in faces for q in (f.a, f.b)}
        # chord sag of the notch below outline.SAG of the local thickness
        d = h.direction
        n = np.array([-d[1], d[0]])
        x = (poly[:k] - h.start) @ d
        xm = np.linspace(x[:-1], x[1:], 9)[1:-1].ravel()
        seg = np.clip(np.searchsorted(x, xm) - 1, 0, k - 2)
        curve = h.start + np.outer(xm, d) - np.outer(0.5 * h.profile.t(xm), n)
        a, b = poly[seg], poly[seg + 1]
        e = (b - a) / np.hypot(*(b - a).T)[:, None]
        r = curve - a
        sag = np.abs(e[:, 0] * r[:, 1] - e[:, 1] * r[:, 0])
        assert np.max(sag / h.profile.t(xm)) < outline.SAG
        assert np.max(sag / h.profile.t(xm)) > 0.2 * outline.SAG    # and not far finer


def test_every_triangle_is_in_one_part(gripper):
    from flexgripper.fem2d import mesher

    polys, size, points, regions = outline.pieces(gripper, 1)
    p, t = mesher.mesh_domain(polys, size, points)
    label = regions(p[:, t].mean(axis=1))
    assert label.min() >= 0
    assert set(label) == set(range(len(regions.names)))


def test_gripper_converges_and_agrees_with_the_assembled_model(gripper):
    from flexgripper.mechanism import analysis
    from flexgripper.mechanism.assembly import assemble

    calls = []
    conv = whole.converged(gripper, levels=(1, 2), progress=lambda k, n: calls.append((k, n)))
    assert calls == [(1, 2), (2, 2)]
    fine = conv.finest
    assert conv.change["gain/piezo"] < 5e-3
    for name in ("input/piezo", "amplification/piezo", "f1", "f2", "f3",
                 "yield_force.pivot_r/piezo", "yield_force.link_r/piezo"):
        assert conv.change[name] < 5e-3, name
    # the device is symmetric; its mesh is not
    assert fine.outputs["jaw_l"][0, 0] == pytest.approx(-fine.outputs["C"][0, 0], rel=1e-3)
    assert fine.stress["pivot_l"][0] == pytest.approx(fine.stress["pivot_r"][0], rel=5e-3)
    assert 0.95 < sum(fine.modal_share) < 1.01
    model = assemble(gripper)
    C = analysis.unit_gains(model)["C"][:, 0]
    assert fine.gain[0] == pytest.approx(C[0], rel=0.03)
    # the jaw's rotation: the rigid fit around C takes none of the other jaw, 0.15 mm away
    for r in conv.history:
        assert r.outputs["C"][2, 0] == pytest.approx(C[2], rel=0.03)
        assert r.outputs["jaw_l"][2, 0] == pytest.approx(-r.outputs["C"][2, 0], rel=1e-3)
    assert fine.frequencies[0] == pytest.approx(model.frequencies[0], rel=0.03)
    again = whole.solve_whole(gripper, 2)
    assert again.cached and again.figures() == fine.figures()
