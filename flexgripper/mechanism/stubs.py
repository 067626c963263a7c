"""Where an elastic body ends and its hinge begins: the hinge's end stubs go to the body.

A hinge's end face on its body is where the outline says the two meet, but it is no place
for a rigid face: the hinge's wide end and the body around it deform together (the root
rotation of a fused flexure, O'Donnell's correction for a cantilever). A rigid face there
makes the mechanism stiffer by about 1.4 % at C on the paper's gripper.

So with elastic bodies each hinge is cut at a distance ``a`` from each end, inside the
notch where the section is already thin (plane sections hold there to the accuracy of beam
kinematics): the stub [0, a] is meshed with its body, fused along the real end face, and
the rigid face sits at the cut, as wide as the profile there. The hinge model keeps the
piece between the cuts: its compliance and mass are those of that piece (the FEM's
compliance distribution of the whole hinge), its stress check is the whole hinge's (the load
at the cut carried to the hinge's end).

The cut: where the thickness has dropped by ``1 - CUT_THICKNESS`` of the way from the end
to the neck, and at least one neck thickness in (Saint-Venant), at most a quarter of the
hinge: 0.2 mm into the paper's right-circular pivots (r 0.5 mm, t 50 um), the fillet's
end of its corner-filleted links, one thickness into a leaf.
"""

from __future__ import annotations

import numpy as np

from .faces import Face

__all__ = ["CUT_THICKNESS", "cuts", "cut_face", "stub", "STUB_SAG"]

#: the cut is where t = t_min + CUT_THICKNESS (t_end - t_min)
CUT_THICKNESS = 0.2
#: chord sag of a stub's polygonised surface, relative to its thickness, as in the
#: whole-plate FEM (1e-3 made the gripper 0.04 % and the elliptical variant 0.05 % stiffer)
STUB_SAG = 1e-4


def cuts(profile) -> tuple[float, float]:
    """(a0, a1) [m]: the stubs' lengths at the hinge's start and at its end."""
    L = profile.length
    x = np.linspace(0.0, L, 4001)
    t = np.asarray(profile.t(x), dtype=float)
    tmin = float(t.min())
    out = []
    for xs, ts in ((x, t), (L - x[::-1], t[::-1])):
        target = tmin + CUT_THICKNESS * (ts[0] - tmin)
        reach = float(xs[int(np.argmax(ts <= target * (1 + 1e-12)))])
        out.append(min(max(reach, min(tmin, 0.25 * L)), 0.25 * L))
    return out[0], out[1]


def _sides(hinge, x):
    """The profile's two sides at axial x (n,) [m]: (low, high) (n, 2), global frame."""
    d = np.asarray(hinge.direction, float)
    n = np.array([-d[1], d[0]])
    half = 0.5 * np.asarray(hinge.profile.t(np.asarray(x, float)), float)
    axis = np.asarray(hinge.start, float)[None, :] + np.asarray(x, float)[:, None] * d[None, :]
    return axis - half[:, None] * n, axis + half[:, None] * n


def _x_cut(hinge, k: int) -> float:
    a0, a1 = cuts(hinge.profile)
    return a0 if k == 0 else hinge.profile.length - a1


def cut_face(hinge, k: int) -> Face:
    """The rigid face where the hinge's stub on its body ``k`` (0: start, 1: end) ends."""
    low, high = _sides(hinge, [_x_cut(hinge, k)])
    return Face(hinge.name, "hinge", low[0], high[0])


def stub(hinge, k: int, size, end_face: Face) -> np.ndarray:
    """(m, 2) polygon of the stub of ``hinge`` on its body ``k``, global frame: from the
    hinge's end face on the body (``end_face`` of faces.py, its ends exact) to its cut (the
    ends of :func:`cut_face` exact), vertices spaced by ``size`` and the chord of STUB_SAG."""
    from ..fem2d.outline import notch_x     # (fem2d.outline reads the mechanism's faces)

    L = hinge.profile.length
    xc = _x_cut(hinge, k)
    x0, x1 = (0.0, xc) if k == 0 else (xc, L)
    x = notch_x(hinge, size, x0, x1, STUB_SAG)
    low, high = _sides(hinge, x)
    cut = cut_face(hinge, k)
    i_cut, i_end = (-1, 0) if k == 0 else (0, -1)
    low[i_cut], high[i_cut] = cut.a, cut.b
    d = np.asarray(hinge.direction, float)
    n = np.array([-d[1], d[0]])
    a, b = end_face.a, end_face.b
    low[i_end], high[i_end] = (a, b) if float((b - a) @ n) > 0 else (b, a)
    return np.vstack([low, high[::-1]])
