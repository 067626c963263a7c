"""The plate's mesher: area and boundary exact, prescribed points kept bit for bit, shared
segments no seam, graded sizes, and a mesh that scikit-fem takes."""

import numpy as np
import pytest

from flexgripper.fem2d import mesher
from flexgripper.fem2d.mesher import boundary_edges, mesh_domain, quality


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def uniform(h):
    return lambda x: np.full(x.shape[1], h)


def area(p, t):
    a, b, c = (p[:, t[i]] for i in range(3))
    return 0.5 * ((b - a)[0] * (c - a)[1] - (b - a)[1] * (c - a)[0])


def polygon_area(q):
    x, y = np.asarray(q, float).T
    return abs(0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def distance_to_edges(x, q):
    """(n,) distance of points x (n, 2) to the edges of polygon q (closed)."""
    a, d = q, np.roll(q, -1, axis=0) - q
    w = x[:, None] - a[None]
    s = np.clip((w * d).sum(-1) / (d * d).sum(-1), 0, 1)
    return np.hypot(*np.moveaxis(w - s[..., None] * d, -1, 0)).min(axis=1)


def boundary_on(p, t, outline):
    """Boundary edges' total length and their ends' largest distance off the outline."""
    e = boundary_edges(t)
    length = np.hypot(*(p[:, e[1]] - p[:, e[0]])).sum()
    ends = np.hstack([p[:, e[0]], p[:, e[1]], p[:, e].mean(axis=1)]).T
    return length, distance_to_edges(ends, np.asarray(outline, float)).max()


def perimeter(q):
    q = np.asarray(q, float)
    return np.hypot(*(np.roll(q, -1, axis=0) - q).T).sum()


def vertex_set(p):
    return {tuple(v) for v in p.T.tolist()}


def check_valid(p, t, want_area):
    assert p.shape[0] == 2 and t.shape[0] == 3 and np.issubdtype(t.dtype, np.integer)
    a = area(p, t)
    assert (a > 0).all()                                   # counter-clockwise, none flat
    assert abs(a.sum() - want_area) <= 1e-9 * want_area
    assert np.array_equal(np.unique(t), np.arange(p.shape[1]))   # every vertex used


def test_unit_square_uniform():
    h = 0.05
    p, t = mesh_domain([rect(0, 0, 1, 1)], uniform(h))
    check_valid(p, t, 1.0)
    length, off = boundary_on(p, t, rect(0, 0, 1, 1))
    assert abs(length - 4) < 1e-12 and off < 1e-15
    assert quality(p, t).min() > 20
    assert 0.5 < t.shape[1] / (2 / h**2) < 2
    e = boundary_edges(t)
    assert 0.7 * h < np.hypot(*(p[:, e[1]] - p[:, e[0]])).mean() < 1.3 * h


def test_l_shape():
    L = [[0, 0], [2, 0], [2, 1], [1, 1], [1, 2], [0, 2]]
    p, t = mesh_domain([L], uniform(0.1))
    check_valid(p, t, 3.0)
    length, off = boundary_on(p, t, L)
    assert abs(length - 8) < 1e-12 and off < 1e-15
    assert quality(p, t).min() > 20
    c = p[:, t].mean(axis=1)
    assert not ((c[0] > 1) & (c[1] > 1)).any()                # nothing in the notch


SLOT = 0.01                                                   # a tenth of the coarse size
U_SHAPE = [[0, 0], [1, 0], [1, 1], [0.5 + SLOT / 2, 1], [0.5 + SLOT / 2, 0.4],
           [0.5 - SLOT / 2, 0.4], [0.5 - SLOT / 2, 1], [0, 1]]


def check_slot(p, t):
    check_valid(p, t, 1 - 0.6 * SLOT)
    length, off = boundary_on(p, t, U_SHAPE)
    assert abs(length - perimeter(U_SHAPE)) < 1e-12 and off < 1e-15
    c = p[:, t].mean(axis=1)
    assert not ((abs(c[0] - 0.5) < SLOT / 2) & (c[1] > 0.4)).any()


def test_u_shape_thin_slot():
    p, t = mesh_domain([U_SHAPE], lambda x: np.where(abs(x[0] - 0.5) < 0.05, SLOT / 2, 0.1))
    check_slot(p, t)
    assert quality(p, t).min() > 20


def test_encroached_slot_segments_are_split(monkeypatch):
    # Without the size's grading near the slot its sides are sampled at the coarse size and
    # a point of one side (the extra vertex) keeps a segment of the other out of the
    # Delaunay triangulation: the segment is split until it is a mesh edge.
    tries = []
    triangulate = mesher._triangulate
    monkeypatch.setattr(mesher, "_graded", lambda size, dom: size)
    monkeypatch.setattr(mesher, "_triangulate",
                        lambda *a: tries.append(1) or triangulate(*a))
    shape = U_SHAPE[:4] + [[0.5 + SLOT / 2, 0.7123]] + U_SHAPE[4:]
    p, t = mesh_domain([shape], uniform(0.1), smooth=0)
    assert len(tries) > 1                                     # one try per split
    check_slot(p, t)


def test_hinge_face_inside_a_longer_edge():
    body = rect(0, 0, 2.5e-3, 1e-3)
    stub = rect(1.1e-3, 1e-3, 1.4e-3, 1.5e-3)               # a 0.3 mm face on a 2.5 mm edge
    p, t = mesh_domain([body, stub], uniform(0.1e-3))
    check_valid(p, t, polygon_area(body) + polygon_area(stub))
    outline = [[0, 0], [2.5e-3, 0], [2.5e-3, 1e-3], [1.4e-3, 1e-3], [1.4e-3, 1.5e-3],
               [1.1e-3, 1.5e-3], [1.1e-3, 1e-3], [0, 1e-3]]
    length, off = boundary_on(p, t, outline)
    assert abs(length - perimeter(outline)) < 1e-9 * length and off < 1e-18
    mid = p[:, boundary_edges(t)].mean(axis=1)
    assert not ((mid[1] == 1e-3) & (mid[0] > 1.1e-3) & (mid[0] < 1.4e-3)).any()
    assert {(1.1e-3, 1e-3), (1.4e-3, 1e-3)} <= vertex_set(p)


def notch(t=0.05e-3, r=0.5e-3, n=200):
    """A right-circular notch, thickness t + 2r - 2 sqrt(r^2 - (x - r)^2) on 0 <= x <= 2r."""
    x = np.linspace(0, 2 * r, n)
    half = (t + 2 * r - 2 * np.sqrt(np.maximum(r**2 - (x - r)**2, 0))) / 2
    return np.vstack([np.stack([x, -half], axis=1), np.stack([x, half], axis=1)[::-1]])


def test_notch_between_blocks():
    hinge = notch()
    end = hinge[0, 1]                                         # half the end thickness
    left, right = rect(-1e-3, -0.6e-3, 0, 0.6e-3), rect(1e-3, -0.6e-3, 2e-3, 0.6e-3)

    def size(x):
        return np.clip(0.012e-3 + 0.3 * np.hypot(x[0] - 0.5e-3, x[1]), 0.012e-3, 0.2e-3)
    p, t = mesh_domain([left, hinge, right], size)
    check_valid(p, t, sum(polygon_area(q) for q in (left, hinge, right)))
    mid = p[:, boundary_edges(t)].mean(axis=1)
    on_faces = np.isin(mid[0], [0, 1e-3]) & (abs(mid[1]) < abs(end))
    assert not on_faces.any()                                 # the shared faces are no seam
    length = np.hypot(*np.diff(p[:, boundary_edges(t)], axis=1)[:, 0]).sum()
    faces = hinge[-1, 1] - hinge[0, 1] + hinge[200, 1] - hinge[199, 1]
    want = perimeter(left) + perimeter(hinge) + perimeter(right) - 2 * faces
    assert abs(length - want) < 1e-9 * want
    assert vertex_set(p) >= {tuple(v) for v in hinge.tolist()}
    assert quality(p, t).min() > 20
    thin = abs(p[0, t].mean(axis=0) - 0.5e-3) < 0.05e-3
    assert thin.sum() > 20                                    # elements across the waist


def test_prescribed_points_are_vertices_bit_for_bit():
    a, b = rect(0, 0, 1e-3, 1e-3), rect(1e-3, 0, 2e-3, 1e-3)[::-1]   # one clockwise
    b = np.vstack([b, b[:1]])                                 # and closed
    points = [(1e-3 / 3, 0.7e-3 / 3), (0.123456789e-3, 0.0), (1e-3, np.pi * 1e-4),
              (1.5e-3 + 1e-17, 2e-3 / 3)]
    p, t = mesh_domain([a, b], uniform(0.1e-3), points)
    check_valid(p, t, 2e-6)
    assert vertex_set(p) >= {tuple(map(float, q)) for q in points} | vertex_set(a.T) | \
        vertex_set(b.T)
    assert len(vertex_set(p)) == p.shape[1]                   # no vertex twice
    mid = p[:, boundary_edges(t)].mean(axis=1)
    assert not ((mid[0] == 1e-3) & (mid[1] > 0) & (mid[1] < 1e-3)).any()
    again = mesh_domain([a, b], uniform(0.1e-3), points)
    assert np.array_equal(again[0], p) and np.array_equal(again[1], t)   # deterministic


@pytest.mark.parametrize("kind", ["graded", "step"])
def test_strongly_graded_size(kind):
    centre = np.array([0.3e-3, 0.4e-3])

    def size(x):
        r = np.hypot(x[0] - centre[0], x[1] - centre[1])
        if kind == "graded":
            return np.minimum(1e-4, 1e-6 + 0.3 * r)
        return np.where(r < 2e-5, 1e-6, 1e-4)                 # a jump of 100
    p, t = mesh_domain([rect(0, 0, 1e-3, 1e-3)], size, [centre])
    check_valid(p, t, 1e-6)
    assert 200 < t.shape[1] < 20_000
    assert quality(p, t).min() > 20
    e = np.vstack([t[[0, 1]], t[[1, 2]]]).reshape(2, -1)
    lengths = np.hypot(*(p[:, e[1]] - p[:, e[0]]))
    assert lengths.min() < 2e-6 and lengths.max() > 5e-5


def test_mesh_is_valid_for_scikit_fem():
    skfem = pytest.importorskip("skfem")
    p, t = mesh_domain([rect(0, 0, 2, 1), rect(0.8, 1, 1.2, 1.5)], uniform(0.1),
                       [(1.0, 0.5)])
    m = skfem.MeshTri(p, t)
    assert m.boundary_facets().size == boundary_edges(t).shape[1]
    one = skfem.Functional(lambda w: 1.0 + 0 * w.x[0])
    assert np.isclose(one.assemble(skfem.Basis(m, skfem.ElementTriP1())), 2.2, rtol=1e-12)


def test_invalid_input_raises():
    with pytest.raises(ValueError, match="overlap|area"):
        mesh_domain([rect(0, 0, 1, 1), rect(0.5, 0, 1.5, 1)], uniform(0.1))
    with pytest.raises(ValueError, match="outside"):
        mesh_domain([rect(0, 0, 1, 1)], uniform(0.1), [(2, 2)])
    with pytest.raises(ValueError, match="size"):
        mesh_domain([rect(0, 0, 1, 1)], lambda x: -np.ones(x.shape[1]))
    with pytest.raises(ValueError, match="piece 0"):
        mesh_domain([[(0, 0), (1, 1), (2, 2)]], uniform(0.1))


def test_quality_and_boundary_edges():
    p = np.array([[0, 1, 0.5, 0], [0, 0, np.sqrt(3) / 2, 1]])
    t = np.array([[0, 1, 2], [0, 1, 3]]).T
    assert np.allclose(quality(p, t), [60, 45])
    e = boundary_edges(np.array([[0, 1, 2], [0, 2, 3]]).T)
    assert sorted(map(tuple, e.T.tolist())) == [(0, 1), (1, 2), (2, 3), (3, 0)]
