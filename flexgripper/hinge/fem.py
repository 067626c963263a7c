"""2-D linear-elastic finite-element solution of one hinge (scikit-fem).

The hinge occupies 0 <= x <= l, |y| <= t(x)/2. The boundary conditions are the ones the
mechanism assembly assumes: the fixed end face x = 0 is clamped; the free end face x = l is
rigid, moving with the free-end centre (l, 0) as u = (Ux - theta y, Uy); the load
(Fx, Fy, Mz) acts on that rigid face. The compliance of the paper's eq. 2 is the response
(Ux, Uy, theta) to unit loads, symmetric by construction (Maxwell-Betti).

Mesh: a structured mesh of the reference strip (x, eta), eta in [-1, 1], carried onto the
hinge by (x, eta) -> (x, eta t(x)/2). The map is applied to every node of a quadratic mesh
(MeshTri2), so the P2 elements are isoparametric and follow the curved notch. Along x the
element length follows the local thickness and the radius of curvature of the notch surface
(graded at the neck); across the thickness the layers are clustered at both surfaces.

Besides the compliance, one solution yields what the rest of the package needs from the
2-D field:

- the compliance *distribution*: the strain energy of the unit load cases accumulated
  along x (a 3x3 matrix G(x), G(0) = 0, G(l) = C). A piece [a, b] of the hinge carries the
  compliance G(b) - G(a) in the hinge-end load basis; this is how segments get their share.
- the surface stress: tangential stress on both notch surfaces per unit load. The notch
  surface is traction-free, so the tangential stress is the only nonzero principal stress
  there and the peak stress under any combined load is max |S @ load| over the samples
  (stress concentration included, no factor needed).

Computations are dimensionless (length 1, E = 1, w = 1, plane stress with the given Poisson
ratio; plane strain maps onto it, see ``materials.effective_modulus``) and scaled back, so a
result depends on the shape of the hinge and Poisson's ratio only and can be cached.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .profiles import Profile

__all__ = ["FemSolution", "FemConvergence", "solve", "converged", "fast", "hinge_mesh",
           "cache_dir", "FAST_MESH", "REFERENCE_LAYERS"]

#: The mesh of the default (fast) model; its error against the converged FEM is measured by
#: ``benchmarks/hinge_methods.py`` and bounded in the tests.
FAST_MESH = dict(layers=8, aspect=6.0, curvature=1.0, grading=1.0)
#: The reference refinement sequence: these layers (each halves every element size) on
#: this mesh.
REFERENCE_LAYERS = (3, 6, 12, 24)
#: most P2 triangles one hinge FEM meshes (about 2 GB and a minute of solving): enough for
#: a hinge 500 times longer than thick at the finest reference mesh
MAX_FEM_ELEMENTS = 250_000
REFERENCE_MESH = dict(aspect=3.0, curvature=2.0, grading=1.0)
_VERSION = "fem-6"
#: Reference coordinates of the six P2 nodes in scikit-fem's order (vertices, then edges
#: 0-1, 1-2, 0-2).
_P2_NODES = np.array([[0.0, 1.0, 0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 1.0, 0.0, 0.5, 0.5]])


@dataclass(frozen=True)
class FemSolution:
    """One FEM solution on one mesh, dimensionless (l = 1, E = 1, w = 1).

    compliance: 3x3, rows (ux, uy, theta), columns (Fx, Fy, Mz).
    x_nodes, energy: the compliance distribution G at the mesh's x-nodes (n, 3, 3).
    surface_x, surface_side, surface_stress: sample points on the notch surfaces (x, +1 top
    / -1 bottom) and the tangential stress there per unit load (n, 3).
    """

    layers: int
    elements: int
    dofs: int
    compliance: np.ndarray
    x_nodes: np.ndarray
    energy: np.ndarray
    surface_x: np.ndarray
    surface_side: np.ndarray
    surface_stress: np.ndarray
    #: max |C - C^T| / max |C| before symmetrising: Maxwell-Betti holds to this round-off
    reciprocity: float = 0.0

    def kt(self, thickness: float) -> tuple[float, float]:
        """Stress concentration (bending, axial): peak surface stress over 6M/t^2 and N/t.

        ``thickness`` is the dimensionless neck thickness t / l.
        """
        peak = np.max(np.abs(self.surface_stress), axis=0)
        return float(peak[2] * thickness ** 2 / 6.0), float(peak[0] * thickness)

    def to_arrays(self) -> dict:
        return {"layers": np.array(self.layers), "elements": np.array(self.elements),
                "dofs": np.array(self.dofs), "compliance": self.compliance,
                "x_nodes": self.x_nodes, "energy": self.energy, "surface_x": self.surface_x,
                "surface_side": self.surface_side, "surface_stress": self.surface_stress,
                "reciprocity": np.array(self.reciprocity)}

    @classmethod
    def from_arrays(cls, a) -> "FemSolution":
        return cls(int(a["layers"]), int(a["elements"]), int(a["dofs"]),
                   np.array(a["compliance"]), np.array(a["x_nodes"]), np.array(a["energy"]),
                   np.array(a["surface_x"]), np.array(a["surface_side"]),
                   np.array(a["surface_stress"]), float(a["reciprocity"]))


def _surface_geometry(profile: Profile, n: int = 8001):
    """Fine samples of x, t, the surface slope y' = t'/2 and its radius of curvature."""
    xs = np.linspace(0.0, profile.length, n)
    t = profile.t(xs)
    dy = np.gradient(0.5 * t, xs)
    d2y = np.gradient(dy, xs)
    with np.errstate(divide="ignore", invalid="ignore"):
        radius = np.where(np.abs(d2y) > 0, (1.0 + dy * dy) ** 1.5 / np.abs(d2y), np.inf)
    return xs, t, dy, radius


def _x_nodes(profile: Profile, layers: int, aspect: float, curvature: float) -> np.ndarray:
    """Nodes along x (in m), breakpoints included.

    Spacing: ``aspect * t(x) / layers`` (elements of about equal shape; 1.5 near the end
    faces), at most
    ``curvature * R(x) / layers`` (R: radius of curvature of the surface, so that a sharp
    notch root is resolved) and at most l / (4 layers).
    """
    l = profile.length
    xs, t, _, radius = _surface_geometry(profile)
    # Within one local thickness of the end faces the idealised clamp disturbs the field:
    # elements there are kept near-square whatever ``aspect`` is.
    near_end = (xs < t) | (xs > l - t)
    local_aspect = np.where(near_end, min(aspect, 1.5), aspect)
    h = np.minimum.reduce([local_aspect * t / layers, curvature * radius / layers,
                           np.full_like(t, l / (4.0 * layers))])
    density = 1.0 / h
    cum = np.concatenate(([0.0], np.cumsum(0.5 * (density[1:] + density[:-1]) * np.diff(xs))))
    inner = set(b for b in profile.breakpoints if 0.0 < b < l)
    if 0.0 < profile.neck < l:
        inner.add(profile.neck)          # a node where the peak stress usually is
    cuts = [0.0] + sorted(inner) + [l]
    nodes = [0.0]
    for a, b in zip(cuts[:-1], cuts[1:]):
        ca, cb = np.interp([a, b], xs, cum)
        n = max(2, int(math.ceil(cb - ca - 1e-6)))
        nodes.extend(np.interp(np.linspace(ca, cb, n + 1)[1:], cum, xs))
        nodes[-1] = b
    return np.array(nodes)


def _eta_nodes(layers: int, grading: float) -> np.ndarray:
    """Nodes across the thickness, eta in [-1, 1], clustered at both surfaces."""
    xi = np.linspace(-1.0, 1.0, layers + 1)
    return np.tanh(grading * xi) / np.tanh(grading) if grading > 0.0 else xi


def hinge_mesh(profile: Profile, layers: int = 6, aspect: float = 2.0, curvature: float = 2.0,
               grading: float = 1.0):
    """Quadratic isoparametric triangle mesh of the dimensionless hinge (length 1).

    Returns (mesh, x_nodes): the x of the structured mesh's columns (dimensionless).
    """
    from skfem import MeshTri, MeshTri2

    l = profile.length
    xn = _x_nodes(profile, layers, aspect, curvature) / l
    elements = 2 * (xn.size - 1) * layers
    most = int(float(os.environ.get("FLEXGRIPPER_MAX_FEM_ELEMENTS", MAX_FEM_ELEMENTS)))
    if elements > most:
        from ..errors import InputError

        raise InputError([f"hinge FEM: this profile (length {l:.4g} m, thinnest "
                          f"{profile.min_thickness:.4g} m: {l / profile.min_thickness:.3g} "
                          f"times longer than thick) needs {elements:.3g} elements at "
                          f"{layers} layers; at most {most:.3g} are meshed "
                          f"(FLEXGRIPPER_MAX_FEM_ELEMENTS). A hinge this slender is a beam: "
                          f"method 'integrated' (or 'closed_form') is exact in that limit"])
    en = _eta_nodes(layers, grading)
    nx, ne = xn.size, en.size
    X, E = np.meshgrid(xn, en, indexing="ij")
    p = np.vstack([X.ravel(), E.ravel()])
    idx = np.arange(nx * ne).reshape(nx, ne)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    # Alternate the diagonal so that the mesh has no preferred direction.
    flip = ((np.arange(nx - 1)[:, None] + np.arange(ne - 1)[None, :]) % 2).ravel() == 1
    t1 = np.where(flip, np.vstack([a, b, d]), np.vstack([a, b, c]))
    t2 = np.where(flip, np.vstack([b, c, d]), np.vstack([a, c, d]))
    mesh2 = MeshTri2.from_mesh(MeshTri(p, np.hstack([t1, t2])))
    doflocs = mesh2.doflocs.copy()
    doflocs[1] = doflocs[1] * 0.5 * profile.t(doflocs[0] * l) / l
    return MeshTri2(doflocs, mesh2.t), xn


def solve(profile: Profile, poisson_ratio: float, layers: int = 6, aspect: float = 2.0,
          curvature: float = 2.0, grading: float = 1.0) -> FemSolution:
    """Solve the three unit load cases (Fx, Fy, Mz) on one mesh; dimensionless result."""
    from scipy.sparse import coo_matrix, csr_matrix
    from scipy.sparse.linalg import splu
    from skfem import Basis, ElementTriP2, ElementVector, Functional, asm
    from skfem.helpers import ddot, sym_grad
    from skfem.models.elasticity import linear_elasticity, linear_stress

    nu = float(poisson_ratio)
    lam, mu = nu / (1.0 - nu * nu), 1.0 / (2.0 * (1.0 + nu))  # plane stress, E = 1
    mesh, xn = hinge_mesh(profile, layers, aspect, curvature, grading)
    basis = Basis(mesh, ElementVector(ElementTriP2()), intorder=4)
    K = asm(linear_elasticity(lam, mu), basis).tocsr()
    n = K.shape[0]
    loc = basis.doflocs
    clamp = basis.get_dofs(lambda q: np.isclose(q[0], 0.0, atol=1e-12)).all()
    rigid = basis.get_dofs(lambda q: np.isclose(q[0], 1.0, atol=1e-12))
    rx, ry = rigid.all("u^1"), rigid.all("u^2")
    fixed = np.zeros(n, dtype=bool)
    fixed[np.concatenate([clamp, rx, ry])] = True
    free = np.flatnonzero(~fixed)
    nf = free.size
    # u = P [u_free; Ux, Uy, theta]: the rigid face follows its centre.
    rows = np.concatenate([free, rx, rx, ry])
    cols = np.concatenate([np.arange(nf), np.full(rx.size, nf), np.full(rx.size, nf + 2),
                           np.full(ry.size, nf + 1)])
    vals = np.concatenate([np.ones(nf), np.ones(rx.size), -loc[1, rx], np.ones(ry.size)])
    P = csr_matrix(coo_matrix((vals, (rows, cols)), shape=(n, nf + 3)))
    rhs = np.zeros((nf + 3, 3))
    rhs[nf:, :] = np.eye(3)
    sol = splu((P.T @ K @ P).tocsc()).solve(rhs)
    C = sol[nf:, :].copy()
    reciprocity = float(np.abs(C - C.T).max() / np.abs(C).max())
    C = 0.5 * (C + C.T)
    # The hinge is symmetric about its axis, so an axial force neither bends nor shears it:
    # these entries are zero (what the solve gives there is round-off).
    C[0, 1:] = C[1:, 0] = 0.0
    U = P @ sol

    # Compliance distribution: element strain energies of the unit cases, by x-column.
    stress = linear_stress(lam, mu)
    fields = [basis.interpolate(U[:, k]) for k in range(3)]
    work = Functional(lambda w: ddot(stress(sym_grad(w["ua"])), sym_grad(w["ub"])))
    cx = mesh.p[0, mesh.t].mean(axis=0)
    col = np.clip(np.searchsorted(xn, cx) - 1, 0, xn.size - 2)
    per_col = np.zeros((xn.size - 1, 3, 3))
    for i in range(3):
        for j in range(i, 3):
            e = np.bincount(col, weights=work.elemental(basis, ua=fields[i], ub=fields[j]),
                            minlength=xn.size - 1)
            per_col[:, i, j] = e
            per_col[:, j, i] = e
    energy = np.concatenate([np.zeros((1, 3, 3)), np.cumsum(per_col, axis=0)])
    energy[:, 0, 1:] = energy[:, 1:, 0] = 0.0    # symmetry, as for C
    # Close the round-off so that G(1) is C exactly.
    energy[-1] = C

    # Surface stress: the stress of each element at its own nodes, averaged over the
    # elements that share a node (P2 stresses are linear in an element), read on the
    # notch surfaces.
    sb = basis.with_element(ElementTriP2())
    at_nodes = Basis(mesh, ElementVector(ElementTriP2()), quadrature=(_P2_NODES, np.ones(6)))
    count = np.bincount(sb.element_dofs.ravel(), minlength=sb.N).astype(float)
    sx = sb.doflocs
    tl = profile.t(sx[0] * profile.length) / profile.length
    top = np.isclose(sx[1], 0.5 * tl, rtol=1e-9, atol=1e-13)
    bottom = np.isclose(sx[1], -0.5 * tl, rtol=1e-9, atol=1e-13)
    # Leave out the corners of the end faces, where the idealised clamp is singular.
    margin = min(0.15 * profile.end_thickness / profile.length, 0.25)
    keep = (top | bottom) & (sx[0] > margin) & (sx[0] < 1.0 - margin)
    idx = np.flatnonzero(keep)
    side = np.where(top[idx], 1.0, -1.0)
    xs_fine, _, dy_fine, _ = _surface_geometry(profile)
    slope = side * np.interp(sx[0, idx] * profile.length, xs_fine, dy_fine)
    tx, ty = 1.0 / np.sqrt(1.0 + slope ** 2), slope / np.sqrt(1.0 + slope ** 2)
    surf = np.zeros((idx.size, 3))
    for k in range(3):
        s = stress(sym_grad(at_nodes.interpolate(U[:, k])))
        comps = []
        for a_, b_ in ((0, 0), (1, 1), (0, 1)):
            acc = np.bincount(sb.element_dofs.T.ravel(), weights=np.asarray(s[a_, b_]).ravel(),
                              minlength=sb.N)
            comps.append(acc[idx] / count[idx])
        sxx, syy, sxy = comps
        surf[:, k] = tx * tx * sxx + ty * ty * syy + 2.0 * tx * ty * sxy
    order = np.lexsort((sx[0, idx], side))
    return FemSolution(layers, mesh.t.shape[1], n, C, xn, energy, sx[0, idx][order],
                       side[order], surf[order], reciprocity)


@dataclass(frozen=True)
class FemConvergence:
    """A refinement sequence and its Richardson extrapolation (dimensionless)."""

    compliance: np.ndarray       # extrapolated
    orders: np.ndarray           # observed convergence order per entry (nan: not monotone)
    history: tuple               # FemSolution per level, coarse to fine
    kt_bending: float
    kt_axial: float

    @property
    def finest(self) -> FemSolution:
        return self.history[-1]

    @property
    def change(self) -> np.ndarray:
        """|finest - extrapolated| / |extrapolated| per entry (0 where the entry is 0)."""
        C, F = self.compliance, self.finest.compliance
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.abs(C) > 1e-12 * np.abs(C).max(), np.abs(F - C) / np.abs(C), 0.0)


def _richardson(values, ratio: float = 2.0):
    """Extrapolate the last three values of a sequence refined by ``ratio``.

    Returns (value, observed order); the finest value where the sequence is not in its
    asymptotic range (differences not shrinking monotonically).
    """
    v = np.asarray(values, dtype=float)
    if v.size < 3:
        return float(v[-1]), math.nan
    d1, d2 = v[-2] - v[-3], v[-1] - v[-2]
    if d2 == 0.0:
        return float(v[-1]), math.inf
    if d1 == 0.0 or np.sign(d1) != np.sign(d2) or abs(d2) >= abs(d1):
        return float(v[-1]), math.nan
    q = d1 / d2
    return float(v[-1] + d2 / (q - 1.0)), math.log(q) / math.log(ratio)


def cache_dir() -> Path | None:
    """Where FEM solutions are kept: $FLEXGRIPPER_CACHE, else ~/.cache/flexgripper/fem.

    ``FLEXGRIPPER_CACHE=off`` disables the disk cache.
    """
    env = os.environ.get("FLEXGRIPPER_CACHE")
    if env == "off":
        return None
    if env:
        return Path(env)
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "flexgripper" / "fem"


def shape_key(profile: Profile, poisson_ratio: float, mesh: dict) -> str:
    """Key of a dimensionless problem: the shape t(x)/l, Poisson's ratio and the mesh."""
    xs = np.linspace(0.0, profile.length, 513)
    h = hashlib.sha256()
    h.update(np.round(profile.t(xs) / profile.length, 12).tobytes())
    h.update(json.dumps([_VERSION, round(float(poisson_ratio), 12), sorted(mesh.items()),
                         [round(b / profile.length, 12) for b in profile.breakpoints]]
                        ).encode())
    return h.hexdigest()[:32]


_memory: dict = {}


def _cached_solve(profile: Profile, poisson_ratio: float, mesh: dict,
                  use_cache: bool = True) -> FemSolution:
    key = shape_key(profile, poisson_ratio, mesh)
    if key in _memory:
        return _memory[key]
    from ..diskcache import load_npz, save_npz

    cdir = cache_dir() if use_cache else None
    path = cdir / f"{key}.npz" if cdir is not None else None
    data = load_npz(path)
    if data is not None:
        try:
            result = FemSolution.from_arrays(data)
            _memory[key] = result
            return result
        except (ValueError, KeyError):
            pass  # a damaged entry is recomputed and rewritten
    result = solve(profile, poisson_ratio, **mesh)
    _memory[key] = result
    save_npz(path, result.to_arrays())
    return result


def fast(profile: Profile, poisson_ratio: float, use_cache: bool = True) -> FemSolution:
    """The default model's FEM: one solve on the fast mesh (``FAST_MESH``), cached.

    A sharp notch (root radius R below the neck thickness t) gets more layers, about
    8 sqrt(t/R), so that the root is resolved as well as a round one.
    """
    return _cached_solve(profile, poisson_ratio, fast_mesh(profile), use_cache)


def fast_mesh(profile: Profile) -> dict:
    """The fast mesh for this profile (see ``fast``)."""
    sharp = profile.min_thickness / profile.notch_radius if profile.notch_radius > 0 else 1.0
    layers = int(min(24, max(FAST_MESH["layers"],
                             math.ceil(FAST_MESH["layers"] * math.sqrt(max(sharp, 0.0))))))
    return dict(FAST_MESH, layers=layers + layers % 2)   # even: the mesh is mirror-symmetric


def converged(profile: Profile, poisson_ratio: float, layers=REFERENCE_LAYERS,
              progress=None, use_cache: bool = True) -> FemConvergence:
    """Reference FEM: the refinement sequence ``layers`` and its Richardson extrapolation."""
    history = []
    for k, n in enumerate(layers):
        mesh = dict(REFERENCE_MESH, layers=int(n))
        history.append(_cached_solve(profile, poisson_ratio, mesh, use_cache))
        if progress is not None:
            progress(k + 1, len(layers))
    stack = np.array([h.compliance for h in history])
    C = np.zeros((3, 3))
    orders = np.full((3, 3), math.nan)
    for i in range(3):
        for j in range(3):
            C[i, j], orders[i, j] = _richardson(stack[:, i, j])
    t_neck = profile.min_thickness / profile.length
    kts = np.array([h.kt(t_neck) for h in history])
    kb, _ = _richardson(kts[:, 0])
    ka, _ = _richardson(kts[:, 1])
    return FemConvergence(C, orders, tuple(history), kb, ka)
