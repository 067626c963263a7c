"""Plane linear elasticity on a triangle mesh: stiffness, mass, rigid faces and stresses.

Quadratic triangles (scikit-fem's ElementTriP2) on the straight-sided mesh of
:func:`flexgripper.fem2d.mesher.mesh_domain`, SI units: a plate of thickness ``w`` [m], so
K is in N/m and M in kg. Plane strain is plane stress with the effective (E', nu')
(:func:`flexgripper.materials.effective_modulus`).

A *rigid face* is a straight piece of the outline whose nodes move as one rigid segment with
its centre: u = (Ux - theta (y - yc), Uy + theta (x - xc)). That is how a hinge's end face is
modelled in the hinge FEM (``hinge/fem.py``), so a body and a hinge meet on the same
kinematics; an actuator pushes through such a face too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlaneFem", "plane_fem", "segment_nodes", "RigidFaces", "rigid_faces",
           "face_constraints",
           "nodal_stress", "von_mises", "point_map", "eigsh_start"]

#: Reference coordinates of the six P2 nodes in scikit-fem's order (vertices, then edges
#: 0-1, 1-2, 0-2).
_P2_NODES = np.array([[0.0, 1.0, 0.0, 0.5, 0.5, 0.0], [0.0, 0.0, 1.0, 0.0, 0.5, 0.5]])


def eigsh_start(n: int) -> np.ndarray:
    """ARPACK's starting vector for an eigsh of n dofs, the same in every process.

    Without one, ARPACK draws it from a generator whose state carries over from call to
    call, so two processes solving the same plate got modes that differ at the solver's
    tolerance (1e-8 of a lockstep run's response): a fixed seed, not a structured vector,
    which a symmetric mechanism's antisymmetric modes would be orthogonal to."""
    return np.random.default_rng(20260509).uniform(-1.0, 1.0, n)


@dataclass(frozen=True)
class PlaneFem:
    """One assembled plate. ``nodes`` (2, N): the P2 nodes; dof 2 i is ux of node i, 2 i + 1
    its uy. ``lam``/``mu``: the 2-D Lame constants [Pa]."""

    basis: object
    K: object
    M: object
    nodes: np.ndarray
    thickness: float
    lam: float
    mu: float

    @property
    def ndof(self) -> int:
        return self.K.shape[0]


def plane_fem(p, t, youngs_modulus: float, poisson_ratio: float, thickness: float,
              density: float) -> PlaneFem:
    """Stiffness and consistent mass of a plate meshed by (p, t), plane stress."""
    from skfem import Basis, BilinearForm, ElementTriP2, ElementVector, MeshTri, asm
    from skfem.helpers import dot
    from skfem.models.elasticity import linear_elasticity

    E, nu = float(youngs_modulus), float(poisson_ratio)
    lam, mu = E * nu / (1.0 - nu * nu), E / (2.0 * (1.0 + nu))
    mesh = MeshTri(np.asarray(p, dtype=float), np.asarray(t))
    basis = Basis(mesh, ElementVector(ElementTriP2()), intorder=4)
    K = (asm(linear_elasticity(lam, mu), basis) * thickness).tocsr()
    mass = BilinearForm(lambda u, v, w: dot(u, v))
    M = (asm(mass, basis) * (density * thickness)).tocsr()
    nodes = basis.doflocs[:, ::2]
    return PlaneFem(basis, K, M, np.ascontiguousarray(nodes), float(thickness), lam, mu)


def segment_nodes(fem: PlaneFem, a, b, tol: float) -> np.ndarray:
    """Indices of the nodes on the segment a-b (within ``tol`` [m] of it)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    d = b - a
    L = float(np.hypot(*d))
    r = fem.nodes - a[:, None]
    s = (d @ r) / L
    off = np.abs(d[0] * r[1] - d[1] * r[0]) / L
    return np.flatnonzero((off <= tol) & (s >= -tol) & (s <= L + tol))


@dataclass(frozen=True)
class RigidFaces:
    """u = P @ [u_free; U_1, ..., U_m]: the plate's dofs from its free dofs and the (Ux, Uy,
    theta) of each rigid face's centre (3 per face, in the order given), with the clamped
    dofs zero. ``free``: the plate dofs that stay unknowns."""

    P: object
    free: np.ndarray
    nfree: int
    nfaces: int


def rigid_faces(fem: PlaneFem, faces, clamped=()) -> RigidFaces:
    """``faces``: (node indices, centre (2,)) per face; ``clamped``: node indices held at
    zero. A node may belong to one face or the clamp only."""
    from scipy.sparse import coo_matrix

    n = fem.ndof
    owner = np.full(fem.nodes.shape[1], -1)
    for k, (idx, _) in enumerate(faces):
        if np.any(owner[idx] != -1):
            raise ValueError("two rigid faces share a node")
        owner[idx] = k
    if np.any(owner[np.asarray(clamped, dtype=int)] != -1):
        raise ValueError("a rigid face touches the clamp")
    held = np.zeros(n, dtype=bool)
    cl = np.asarray(clamped, dtype=int)
    held[2 * cl] = held[2 * cl + 1] = True
    held[np.repeat(2 * np.flatnonzero(owner >= 0), 2) + np.tile([0, 1], (owner >= 0).sum())] = True
    free = np.flatnonzero(~held)
    nf = free.size
    rows, cols, vals = [free], [np.arange(nf)], [np.ones(nf)]
    for k, (idx, centre) in enumerate(faces):
        idx = np.asarray(idx)
        dx, dy = fem.nodes[0, idx] - centre[0], fem.nodes[1, idx] - centre[1]
        c = nf + 3 * k
        ones = np.ones(idx.size)
        rows += [2 * idx, 2 * idx, 2 * idx + 1, 2 * idx + 1]
        cols += [np.full(idx.size, c), np.full(idx.size, c + 2), np.full(idx.size, c + 1),
                 np.full(idx.size, c + 2)]
        vals += [ones, -dy, ones, dx]
    P = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(n, nf + 3 * len(faces))).tocsr()
    return RigidFaces(P, free, nf, len(faces))


def face_constraints(fem: PlaneFem, faces, tol: float):
    """(RigidFaces, masters): each face (``mechanism.faces.Face``) on the plate's outline
    made rigid, in the order given, except the clamps, which are held; ``tol`` [m] finds
    the nodes on each face."""
    masters = [f for f in faces if f.role != "clamp"]
    held = [segment_nodes(fem, f.a, f.b, tol) for f in faces if f.role == "clamp"]
    rf = rigid_faces(fem, [(segment_nodes(fem, f.a, f.b, tol), f.centre) for f in masters],
                     np.concatenate(held) if held else np.zeros(0, int))
    return rf, masters


def nodal_stress(fem: PlaneFem, U: np.ndarray) -> np.ndarray:
    """(3, N[, k]) stresses (sxx, syy, sxy) [Pa] at the nodes of displacement field(s) U:
    each element's stress at its own nodes (linear in a P2 element), averaged over the
    elements that share a node."""
    from skfem import Basis, ElementTriP2, ElementVector
    from skfem.helpers import sym_grad
    from skfem.models.elasticity import linear_stress

    U = np.asarray(U, dtype=float)
    single = U.ndim == 1
    U = U[:, None] if single else U
    mesh = fem.basis.mesh
    at_nodes = Basis(mesh, ElementVector(ElementTriP2()), quadrature=(_P2_NODES, np.ones(6)))
    scalar = fem.basis.with_element(ElementTriP2())
    dofs = scalar.element_dofs                                  # (6, elements)
    count = np.bincount(dofs.ravel(), minlength=scalar.N).astype(float)
    stress = linear_stress(fem.lam, fem.mu)
    out = np.zeros((3, scalar.N, U.shape[1]))
    for k in range(U.shape[1]):
        s = stress(sym_grad(at_nodes.interpolate(U[:, k])))
        for c, (i, j) in enumerate(((0, 0), (1, 1), (0, 1))):
            acc = np.bincount(dofs.T.ravel(), weights=np.asarray(s[i, j]).ravel(),
                              minlength=scalar.N)
            out[c, :, k] = acc / count
    return out[..., 0] if single else out


def von_mises(s: np.ndarray, nu_strain: float | None = None) -> np.ndarray:
    """Von Mises stress of (sxx, syy, sxy) [Pa]; plane strain adds szz = nu (sxx + syy)."""
    sxx, syy, sxy = s[0], s[1], s[2]
    szz = 0.0 if nu_strain is None else nu_strain * (sxx + syy)
    return np.sqrt(0.5 * ((sxx - syy) ** 2 + (syy - szz) ** 2 + (szz - sxx) ** 2)
                   + 3.0 * sxy ** 2)


def point_map(fem: PlaneFem, point) -> np.ndarray:
    """(3, ndof): (ux, uy, theta) at ``point`` from the plate's dofs: the displacement
    interpolated there, and the rotation of the least-squares rigid fit to the nodes of the
    element holding the point and of the elements that share a vertex with it (the
    material's local rotation, converging with the mesh; only material connected to the
    point, never across a slot)."""
    point = np.asarray(point, dtype=float)
    S = np.zeros((3, fem.ndof))
    S[:2] = fem.basis.probes(point[:, None]).toarray()          # (ux, uy) at the point
    mesh = fem.basis.mesh
    home = int(mesh.element_finder()(point[:1], point[1:])[0])
    touching = np.flatnonzero(np.isin(mesh.t, mesh.t[:, home]).any(axis=0))
    near = np.unique(fem.basis.element_dofs[:, touching][::2] // 2)
    r = fem.nodes[:, near] - point[:, None]
    rx, ry = r[0] - r[0].mean(), r[1] - r[1].mean()
    J = float((rx * rx + ry * ry).sum())
    m = near.size
    # theta = sum(rx uy - ry ux) / J over the nodes, with their mean motion removed
    S[2, 2 * near + 1] += rx / J
    S[2, 2 * near] -= ry / J
    S[2, 2 * near + 1] -= rx.sum() / (J * m)
    S[2, 2 * near] += ry.sum() / (J * m)
    return S
