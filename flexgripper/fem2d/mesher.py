"""Unstructured triangle mesh of a union of polygons (the plate's pieces), graded by a size field.

Hand-written: none of our dependencies meshes a polygon (scikit-fem only has structured meshes).

(1) Every piece vertex and given point is a prescribed vertex, bit for bit; one on another
piece's edge splits it, so that a segment two pieces share is one pair of vertices. (2) The
size field is graded (its growth bounded by GRADE) and every segment sampled once at spacing
following it. (3) Interior candidates are a quadtree's leaves, thinned to a maximal set SPACING
sizes apart and CLEAR from the boundary. (4) scipy's Delaunay triangulation keeps the triangles
with their centroid in the union; a boundary segment it misses (encroached, as in a thin slot)
is split at its midpoint and the triangulation tried again. (5) Laplacian smoothing of the free
vertices, a move kept only if no triangle turns over or gets much worse, with one new Delaunay
triangulation after the first step. (6) Checks of the area, the boundary and the orientation.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.spatial import Delaunay, cKDTree

__all__ = ["mesh_domain", "boundary_edges", "quality"]

TOL = 1e-11        # prescribed points this close (times the diameter) are one; on an edge
LEAF = 1.0         # a quadtree cell is a leaf below LEAF local sizes
JITTER = 0.5       # candidates move at random by JITTER/2 cells (a lattice's few distances
#                    would make the thinned density jump with the size)
SPACING = 0.7      # interior points at least SPACING local sizes apart
CLEAR = 0.7        # and CLEAR from the boundary points
KEEP = 30.0        # smoothing keeps a move that leaves the vertex's least angle above KEEP
GRADE = 0.25       # the size grows by at most GRADE a unit distance
RETRIES = 20       # splits of missed boundary segments before giving up
MOST_CELLS = 4_000_000    # a guard against a size field far too fine for the domain
_RNG_SEED = 0


def mesh_domain(pieces, size, points=(), smooth=5) -> tuple[np.ndarray, np.ndarray]:
    """Unstructured triangle mesh of the union of polygons.

    pieces: list of polygons, each an (k, 2) array-like of vertices [m], either orientation,
        simple (not self-intersecting). Pieces do not overlap in their interiors but may touch
        along shared boundary segments, fully or partly (e.g. a short hinge end face lying
        inside a longer body edge, or two polygons sharing a whole edge). The mesh covers the
        union with no seam: triangles cross the shared segments freely.
    size: callable taking an (2, n) array of points and returning (n,) target element sizes
        [m] (edge length), > 0, may vary strongly (factor 100 across the domain).
    points: (m, 2) extra points that must be mesh vertices (on the boundary or inside), e.g. an
        output point or the two ends of a face that lies inside a longer edge.
    smooth: Laplacian smoothing steps of the interior vertices (0: none).
    Returns (p, t): p (2, n) vertex coordinates, t (3, m) int triangles, counter-clockwise.

    The size is taken graded (growing by at most GRADE a unit distance) and, near prescribed
    points closer together than it asks for, no coarser than their spacing. Prescribed points
    closer than TOL times the domain's diameter are one (the first given), and a point that
    close to an edge lies on it. Raises ValueError when the input is invalid or a check of the
    result fails (area, boundary, orientation). The same input gives the same mesh.
    """
    dom = _Domain(pieces, points)
    size = _graded(size, dom)
    fixed, outer = dom.boundary(size)
    cand, hc = _quadtree(dom.lo, dom.hi, size, JITTER, probes=1)   # size is graded now
    inside = dom.inside(cand)
    cand, hc = cand[inside], hc[inside]
    box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])   # no domain segment on the hull
    frame = (dom.lo + dom.hi) / 2 + (dom.hi - dom.lo).max() * box
    for _ in range(RETRIES + 1):
        x = np.vstack([fixed, _interior(cand, hc, fixed, outer)])
        t, missing = _triangulate(x, frame, outer, dom.inside)
        if not missing.any():
            break
        u, v = outer[missing].T                    # split the missed ones in two
        ids = len(fixed) + np.arange(len(u))
        fixed = np.vstack([fixed, (fixed[u] + fixed[v]) / 2])
        outer = np.vstack([outer[~missing], np.stack([u, ids], 1), np.stack([ids, v], 1)])
    else:
        raise ValueError(f"boundary not recovered: {missing.sum()} boundary segments are "
                         f"not mesh edges after {RETRIES} midpoint splits")
    for it in range(smooth):
        x = _laplace(x, t, len(fixed))
        if it == 0:
            t2, missing = _triangulate(x, frame, outer, dom.inside)
            t = t if missing.any() else t2
    used = dom.verify(x, t, outer)
    return np.ascontiguousarray(x[used].T), np.ascontiguousarray((np.cumsum(used) - 1)[t].T)


def boundary_edges(t) -> np.ndarray:
    """(2, e) vertex pairs of the edges that belong to one triangle only, each in its
    triangle's order (domain on the left when t is counter-clockwise)."""
    e = _edges(np.asarray(t).T)
    _, inv, cnt = np.unique(_keys(e), return_inverse=True, return_counts=True)
    return e[cnt[inv.reshape(-1)] == 1].T


def quality(p, t) -> np.ndarray:
    """Per-triangle minimum angle [degrees] (60 for an equilateral triangle, 0 degenerate)."""
    return _min_angle(np.asarray(p, dtype=float).T, np.asarray(t).T)


class _Domain:
    """The pieces (counter-clockwise), the prescribed points P and the segments between them:
    `outer` on the union's boundary, `shared` by two pieces."""

    def __init__(self, pieces, points):
        from matplotlib.path import Path     # its point-in-polygon test, loaded when used
        self.pieces, self.area = _pieces(pieces)
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        if not np.isfinite(pts).all():
            raise ValueError("points must be finite")
        xy = np.vstack(self.pieces + [pts])
        self.lo, self.hi = xy.min(axis=0), xy.max(axis=0)
        self.tol = TOL * float(np.hypot(*(self.hi - self.lo)))
        self.P, idx = _merge(xy, self.tol)
        ends = np.cumsum([len(q) for q in self.pieces])
        segs = _split(np.split(idx[:ends[-1]], ends[:-1]), self.P, self.tol)
        self.outer, self.shared = _classify(segs)
        self.paths = [Path(q) for q in self.pieces]
        loose = np.setdiff1d(idx[ends[-1]:], segs)
        if loose.size and not self.inside(self.P[loose]).all():
            raise ValueError("points outside the pieces: "
                             f"{self.P[loose][~self.inside(self.P[loose])].tolist()}")

    def boundary(self, size):
        """All boundary points (P first, then the samples of the outer segments, then those of
        the shared ones) and the outer fine edges. A sample of a shared segment (not a
        boundary, so free to go) is left out when it is closer than CLEAR to another point."""
        X, edges = _sample(self.P, self.outer, size)
        fixed = np.vstack([self.P, X])
        if not len(self.shared):
            return fixed, edges
        S = _sample(self.P, self.shared, size)[0]
        S = S[cKDTree(fixed).query(S)[0] >= CLEAR * _size(size, S)]
        return np.vstack([fixed, S]), edges

    def inside(self, x):
        """Whether each point is in the union (strictly inside a piece or on a shared
        segment; points on the union's boundary are not decided)."""
        ins = np.zeros(len(x), bool)
        for path in self.paths:
            ins |= path.contains_points(x)
        if len(self.shared) and not ins.all():
            ins[~ins] = _distance(x[~ins], self.P, self.shared) <= self.tol
        return ins

    def verify(self, x, t, outer):
        """Raise ValueError unless the mesh is the union (area, boundary, orientation, the
        prescribed points); the mask of the points that are vertices."""
        a = _areas(x, t)
        if not (a > 0).all():
            raise ValueError(f"{(a <= 0).sum()} triangles with zero or negative area")
        if abs(a.sum() - self.area) > 1e-9 * self.area:
            raise ValueError(f"mesh area {a.sum():.12g} is not the pieces' total area "
                             f"{self.area:.12g} (overlapping pieces?)")
        be = boundary_edges(t.T).T
        kb, ko = _keys(be), _keys(outer)
        lost, extra = (~np.isin(ko, kb)).sum(), (~np.isin(kb, ko)).sum()
        if lost or extra:
            raise ValueError(f"mesh boundary is not the union's boundary: {lost} boundary "
                             f"segments not covered, {extra} mesh boundary edges elsewhere")
        length = _lengths(x, be).sum()
        perimeter = _lengths(self.P, self.outer).sum()
        if abs(length - perimeter) > 1e-9 * perimeter:
            raise ValueError(f"mesh boundary length {length:.12g} is not the union's "
                             f"perimeter {perimeter:.12g}")
        used = np.zeros(len(x), bool)
        used[t] = True
        if not used[:len(self.P)].all():
            raise ValueError("prescribed points are not mesh vertices: "
                             f"{self.P[~used[:len(self.P)]].tolist()}")
        return used


def _graded(size, dom):
    """The size field with its growth bounded by GRADE (a unit distance): the least of it and
    of h_i + GRADE |x - x_i| over seeds x_i, the leaves of a first quadtree (h_i the size
    there) and the prescribed points (h_i their distance to the nearest other one, or segment
    when that is farther than the size, so that a finely polygonised curve, or a point near an
    edge, meets no coarse element).
    Seeds are taken by octaves of h_i, the nearest of each."""
    c, h = _quadtree(dom.lo, dom.hi, size)
    gap, hp = cKDTree(dom.P).query(dom.P, k=2)[0][:, 1], _size(size, dom.P)
    far = np.flatnonzero(gap >= hp)          # for the others the nearest point is near enough
    segs = np.vstack([dom.outer, dom.shared])
    gap[far] = np.minimum(gap[far], _distance(dom.P[far], dom.P, segs, own=far))
    seeds = np.vstack([dom.P, c])
    hs = np.concatenate([np.minimum(gap, hp), h])
    octave = np.floor(np.log2(hs / hs.max())).astype(int)
    groups = [(cKDTree(seeds[octave == k]), hs[octave == k]) for k in np.unique(octave)
              if k < -1]
    if not groups:
        return size

    def bounded(xy):
        out = np.asarray(size(xy), dtype=float)
        for tree, hk in groups:
            d, j = tree.query(xy.T, workers=-1)
            out = np.minimum(out, hk[j] + GRADE * d)
        return out
    return bounded


def _pieces(pieces):
    """The pieces counter-clockwise, without a closing repeat, and their total area."""
    out, total = [], 0.0
    for k, q in enumerate(pieces):
        q = np.array(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != 2:
            raise ValueError(f"piece {k}: vertices must be an (k, 2) array, not {q.shape}")
        q = q[:-1] if len(q) > 1 and np.array_equal(q[0], q[-1]) else q
        x, y = q.T
        a = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
        if len(q) < 3 or not a or not np.isfinite(q).all():
            raise ValueError(f"piece {k}: fewer than 3 vertices, zero area or not finite")
        out.append(q if a > 0 else q[::-1])
        total += abs(a)
    if not out:
        raise ValueError("no pieces to mesh")
    return out, total


def _merge(xy, tol):
    """Rows of xy without repeats, points within tol taken as the first; (P, index of each)."""
    _, first, inv = np.unique(xy, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    P, idx = xy[first[order]], rank[inv.reshape(-1)]
    root = np.arange(len(P))
    for i, j in sorted(map(tuple, cKDTree(P).query_pairs(tol, output_type="ndarray"))):
        ri, rj = root[i], root[j]
        root[root == max(ri, rj)] = min(ri, rj)
    keep, root = np.unique(root, return_inverse=True)
    return P[keep], root.reshape(-1)[idx]


def _split(pieces, P, tol):
    """Directed segments (s, 2) of the pieces' edges, each split at the prescribed points on
    it."""
    tree, segs = cKDTree(P), []
    for idx in pieces:
        nxt = np.roll(idx, -1)
        a, b = P[idx], P[nxt]
        near = tree.query_ball_point((a + b) / 2, np.hypot(*(b - a).T) / 2 + tol)
        for i, j, pa, d, c in zip(idx, nxt, a, b - a, near):
            if i == j:
                continue
            c = np.setdiff1d(c, [i, j])
            w = P[c] - pa
            s = w @ d / (d @ d)
            off = np.abs(w[:, 0] * d[1] - w[:, 1] * d[0]) / np.hypot(*d)
            on = (s > 0) & (s < 1) & (off <= tol)
            chain = np.concatenate([[i], c[on][np.argsort(s[on])], [j]])
            segs.append(np.stack([chain[:-1], chain[1:]], axis=1))
    return np.vstack(segs).astype(np.int64)


def _classify(segs):
    """(outer, shared): segments of one piece; one copy of those of two (opposite ways)."""
    key = _keys(segs)
    _, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
    cnt = cnt[inv.reshape(-1)]
    if cnt.max() > 2:
        raise ValueError("pieces overlap: a segment belongs to more than two pieces")
    two = segs[cnt == 2][np.argsort(key[cnt == 2], kind="stable")]
    if (two[0::2, 0] == two[1::2, 0]).any():
        raise ValueError("pieces overlap: two pieces run the same way along a segment")
    return segs[cnt == 1], two[0::2]


def _sample(P, segs, size):
    """Points along the segments at spacing following size: (X, the fine edges) with the new
    points numbered from len(P)."""
    a, d = P[segs[:, 0]], P[segs[:, 1]] - P[segs[:, 0]]
    length = np.hypot(*d.T)
    t0 = np.linspace(0, 1, 17)
    h0 = _size(size, (a[:, None] + t0[:, None] * d[:, None]).reshape(-1, 2))
    m = np.clip(np.ceil(8 * length / h0.reshape(-1, 17).min(1)), 16, 4096).astype(int) + 1
    first = np.concatenate([[0], np.cumsum(m)[:-1]])
    seg = np.repeat(np.arange(len(segs)), m)
    t = (np.arange(m.sum()) - first[seg]) / (m[seg] - 1)
    f = 1 / _size(size, a[seg] + t[:, None] * d[seg])
    step = 0.5 * (f[1:] + f[:-1]) * np.diff(t) * length[seg[1:]]
    G = np.concatenate([[0], np.cumsum(np.where(seg[1:] == seg[:-1], step, 0))])
    total = G[first + m - 1] - G[first]
    n = np.maximum(1, np.rint(total)).astype(int)            # fine edges a segment
    if n.sum() > MOST_CELLS:
        raise ValueError(f"size field asks for {n.sum()} boundary points")
    eseg = np.repeat(np.arange(len(segs)), n)
    k = np.arange(n.sum()) - np.concatenate([[0], np.cumsum(n)[:-1]])[eseg]
    inner = k > 0
    ts = np.interp(G[first[eseg]] + k * total[eseg] / n[eseg], G, seg + t)[inner]
    X = a[eseg[inner]] + (ts - eseg[inner])[:, None] * d[eseg[inner]]
    ids = len(P) + np.arange(len(X))
    start, stop = segs[eseg, 0].copy(), segs[eseg, 1].copy()
    start[inner] = ids
    stop[np.flatnonzero(inner) - 1] = ids
    return X, np.stack([start, stop], axis=1)


def _quadtree(lo, hi, size, jitter=0.0, probes=5):
    """Centres of the leaves of a quadtree over the box, refined until a cell's side is below
    LEAF times the least size at its centre and (probes=5) its corners, and that size; each
    centre moved at random by up to jitter/2 cell sides along x and y."""
    side = float((hi - lo).max())
    c, s, leaves, sizes, count = ((lo + hi) / 2)[None], side, [], [], 1
    rng = np.random.default_rng(_RNG_SEED)
    corners = np.array([[0, 0], [-1, -1], [1, -1], [-1, 1], [1, 1]])[:probes] / 2
    kids = np.array([[-1, -1], [1, -1], [-1, 1], [1, 1]]) / 4
    while len(c):
        h = _size(size, (c[:, None] + corners * s).reshape(-1, 2)).reshape(len(c), -1).min(1)
        leaf = s <= LEAF * h
        leaves.append(c[leaf] + jitter * s * (rng.random((leaf.sum(), 2)) - 0.5))
        sizes.append(h[leaf])
        count += 4 * (~leaf).sum()
        if count > MOST_CELLS or s < 1e-12 * side:
            raise ValueError(f"size field too fine for the domain: more than {count} "
                             f"quadtree cells (cells of {s / 2:.3g} m)")
        c, s = (c[~leaf][:, None] + kids * s).reshape(-1, 2), s / 2
        c = c[((c > lo - s / 2) & (c < hi + s / 2)).all(axis=1)]
    return np.vstack(leaves), np.concatenate(sizes)


def _interior(cand, hc, fixed, outer):
    """The candidates kept as interior points: CLEAR from the fixed points, encroaching on no
    outer edge, then a maximal set SPACING apart."""
    if not len(cand):
        return cand
    keep = cKDTree(fixed).query(cand)[0] >= CLEAR * hc
    mid, half = fixed[outer].mean(axis=1), _lengths(fixed, outer) / 2
    d, j = cKDTree(mid).query(cand, k=min(4, len(mid)))
    keep &= ~(d.reshape(len(cand), -1) < 1.05 * half[j.reshape(len(cand), -1)]).any(axis=1)
    cand, hc = cand[keep], hc[keep]
    return cand[_independent(cand, hc)]


def _independent(x, h, k=int(np.ceil(np.pi * (2 * SPACING / LEAF) ** 2)) + 4):
    """Mask of a maximal set of points no two closer than SPACING times their mean size
    (Luby's parallel maximal independent set, random priorities of a fixed seed)."""
    n = len(x)
    if n < 2:
        return np.ones(n, bool)
    d, j = cKDTree(x).query(x, k=min(k, n), workers=-1)
    d, j = d[:, 1:], j[:, 1:]
    conflict = d < SPACING * 0.5 * (h[:, None] + h[j])
    prio = np.random.default_rng(_RNG_SEED).permutation(n)
    state = np.zeros(n, np.int8)                    # 0 open, 1 chosen, -1 out
    todo = np.arange(n)
    while todo.size:
        jj, cc = j[todo], conflict[todo]
        rival = np.where(cc & (state[jj] == 0), prio[jj], -1).max(axis=1)
        won = todo[prio[todo] > rival]
        state[won] = 1
        lost = j[won][conflict[won]]
        state[lost[state[lost] == 0]] = -1
        todo = todo[state[todo] == 0]
        state[todo[(conflict[todo] & (state[j[todo]] == 1)).any(axis=1)]] = -1
        todo = todo[state[todo] == 0]
    return state == 1


def _triangulate(x, frame, outer, inside):
    """Delaunay triangles (m, 3) of x in the union, counter-clockwise, and the mask of the
    outer edges that are not edges of the triangulation."""
    z = np.vstack([x, frame])
    tri = Delaunay((z - z.min(axis=0)) / np.ptp(z, axis=0).max())
    if len(tri.coplanar):
        bad = tri.coplanar[:, 0]
        raise ValueError(f"points too close together to triangulate: {z[bad].tolist()[:5]}")
    t = tri.simplices[(tri.simplices < len(x)).all(axis=1)]
    missing = ~np.isin(_keys(outer), _keys(_edges(t)))
    a = _areas(x, t)
    t = np.where((a < 0)[:, None], t[:, [0, 2, 1]], t)[a != 0]
    return t[inside(x[t].mean(axis=1))], missing


def _laplace(x, t, nfixed):
    """One Laplacian step of the vertices from nfixed on; a vertex stays where it was when
    the least angle of its triangles would drop below both its old value and KEEP degrees,
    or one of them would turn over."""
    n, e = len(x), _edges(t)
    adj = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
    adj = ((adj + adj.T) > 0).astype(float)
    deg = np.asarray(adj.sum(axis=1)).reshape(-1)
    moved = (np.arange(n) >= nfixed) & (deg > 0)
    new = x.copy()
    new[moved] = (adj @ x)[moved] / deg[moved, None]
    least = np.minimum(_vertex_min(_min_angle(x, t), t, n), KEEP)
    for _ in range(100):
        q = np.where(_areas(new, t) > 0, _min_angle(new, t), -1.0)
        back = moved & (_vertex_min(q, t, n) < least)
        if not back.any():
            return new
        new[back], moved = x[back], moved & ~back
    return x


def _vertex_min(q, t, n):
    """The least value q of a triangle at each of the n vertices (inf at a vertex of none)."""
    out = np.full(n, np.inf)
    np.minimum.at(out, t.reshape(-1), np.repeat(q, 3))
    return out


def _size(size, xy):
    if not len(xy):
        return np.zeros(0)
    h = np.broadcast_to(np.asarray(size(np.ascontiguousarray(xy.T)), dtype=float), len(xy))
    if not (np.isfinite(h) & (h > 0)).all():
        raise ValueError("size must return finite sizes > 0")
    return h


def _areas(x, t):
    """Signed areas of the triangles (m, 3) of points x (n, 2)."""
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    u, v = b - a, c - a
    return 0.5 * (u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])


def _min_angle(x, t):
    """Minimum angles [degrees] of the triangles (m, 3) of points x (n, 2): the angle
    opposite the shortest edge, sin = 2 area l_min / (l_0 l_1 l_2)."""
    a, b, c = x[t[:, 0]], x[t[:, 1]], x[t[:, 2]]
    u, v, w = b - a, c - b, a - c
    l2 = np.stack([(u * u).sum(1), (v * v).sum(1), (w * w).sum(1)])
    area2 = np.abs(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
    with np.errstate(invalid="ignore", divide="ignore"):
        sine = area2 * np.sqrt(l2.min(axis=0) / l2.prod(axis=0))
    return np.degrees(np.arcsin(np.clip(np.nan_to_num(sine), 0, 1)))


def _edges(t):
    """The (3m, 2) directed edges of the triangles (m, 3)."""
    return np.vstack([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])


def _keys(e):
    """One int64 key per undirected edge (e, 2)."""
    e = np.sort(e, axis=1).astype(np.int64)
    return e[:, 0] << 32 | e[:, 1]


def _lengths(x, e):
    return np.hypot(*(x[e[:, 1]] - x[e[:, 0]]).T)


def _distance(x, P, segs, own=None):
    """(n,) distance of each point x to the nearest segment of P, not counting for point i
    those with an end own[i] (own: increasing vertex numbers)."""
    (ax, ay), (dx, dy) = P[segs[:, 0]].T, (P[segs[:, 1]] - P[segs[:, 0]]).T
    out, step, col = np.empty(len(x)), max(1, 2**20 // len(segs)), np.arange(len(segs))
    for i in range(0, len(x), step):
        wx, wy = x[i:i + step, :1] - ax, x[i:i + step, 1:] - ay
        s = np.clip((wx * dx + wy * dy) / (dx * dx + dy * dy), 0, 1)
        r2 = (wx - s * dx) ** 2 + (wy - s * dy) ** 2
        if own is not None:
            for end in segs.T:
                row = np.searchsorted(own[i:i + step], end)
                hit = own[i:i + step][np.minimum(row, len(r2) - 1)] == end
                r2[row[hit], col[hit]] = np.inf
        out[i:i + step] = np.sqrt(r2.min(axis=1))
    return out
