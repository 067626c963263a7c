"""An elastic body: the FEM of its outline condensed onto its faces (Craig-Bampton).

The body's outline is meshed (``fem2d.mesher``) and solved in plane stress with quadratic
triangles (``fem2d.plane``), with the same E, nu, density and plate thickness as its hinges.
Each face (``faces.Face``: hinge ends, actuator and reaction faces) is rigid and moves with
its centre, 3 dofs (Ux, Uy, theta) in the global frame; a grounded body's clamp is held.

Reduced coordinates r = [faces' (Ux, Uy, theta); eta]: u = Psi q + Phi eta, with
- the constraint modes Psi = -K_ii^-1 K_ib (Guyan): the static field of a unit motion of one
  face dof, the others held. With loads only on the faces (they are the only places loaded)
  they make the statics exact: the condensed stiffness K_bb + K_bi Psi is the body's exact
  stiffness at its faces;
- the fixed-interface modes Phi (faces held), each scaled to a largest nodal displacement
  of 1 (its coordinate is in metres), those below
  ``body_modes_below``: the body's own dynamics, convergent as the cut-off rises.

Any linear quantity of the field maps onto r once: the motion of an output point (its
displacement, and the rotation of the material around it), the body's mass-weighted rigid
motion at its centroid, and the nodal stresses for the body's peak stress. Results are cached
by geometry, material and mesh, like the hinge FEMs.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, replace

import numpy as np

from ..fem2d import plane
from ..materials import effective_modulus
from .faces import body_faces

__all__ = ["ElasticBody", "elastic_body", "body_fem", "MESH_DIVISIONS"]

#: elements across the body's size: h = sqrt(area) / MESH_DIVISIONS away from faces (the
#: default mesh; tests and ``validate`` measure its error by refining)
MESH_DIVISIONS = 24
_VERSION = "body-5"
#: what a cache entry holds besides its points
_ENTRY = {"K", "M", "mode_frequencies", "field", "face_ends", "stress", "nodes", "p", "t"}


@dataclass(frozen=True)
class ElasticBody:
    """The reduced body: K, M on r (3 per face, then one per body mode), SI units.

    points: name -> (3, nr) (ux, uy, theta) of that point; 'centroid' is the mass-weighted
    rigid motion of the whole body. field (2 N, nr): the nodal displacements; stress
    (3, N', nr): the stresses [Pa] at the N' nodes in the body's own outline (not its
    hinges' stubs); p, t: the mesh; nodes (2, N): the P2 nodes.
    """

    name: str
    faces: tuple
    K: np.ndarray
    M: np.ndarray
    mode_frequencies: np.ndarray
    points: dict
    field: np.ndarray
    stress: np.ndarray
    nodes: np.ndarray
    p: np.ndarray
    t: np.ndarray

    @property
    def modes(self) -> int:
        return int(self.mode_frequencies.size)

    @property
    def size(self) -> int:
        return int(self.K.shape[0])

    @property
    def elements(self) -> int:
        return int(self.t.shape[1])


def _constraint_and_modes(fem, rf, cut_hz: float):
    """(Kt, Mt, T, frequencies): the plate on [free dofs; face masters], and the reduction
    T from r = [masters; eta] (constraint modes, then the fixed-interface modes below
    ``cut_hz``, found by doubling the count asked of eigsh until one lies above it)."""
    from scipy.sparse.linalg import eigsh, splu

    P = rf.P
    Kt = (P.T @ fem.K @ P).tocsr()
    Mt = (P.T @ fem.M @ P).tocsr()
    nf, nb = rf.nfree, 3 * rf.nfaces
    Kii = Kt[:nf, :nf].tocsc()
    Kib = Kt[:nf, nf:].toarray()
    Psi = -splu(Kii).solve(Kib) if nf else np.zeros((0, nb))
    lam_cut = (2.0 * np.pi * cut_hz) ** 2
    Phi, lam = np.zeros((nf, 0)), np.zeros(0)
    k = min(12, nf - 2)
    while k > 0:
        w, V = eigsh(Kii, k=k, M=Mt[:nf, :nf].tocsc(), sigma=0.0, which="LM",
                     v0=plane.eigsh_start(nf))
        order = np.argsort(w)
        w, V = w[order], V[:, order]
        if w[-1] > lam_cut or k >= min(200, nf - 2):
            keep = w <= lam_cut
            Phi, lam = V[:, keep], w[keep]
            # each mode's coordinate in metres: its largest nodal displacement, so that
            # its mass is of the body's order, not 1 (a well-scaled M for any solver)
            Phi = Phi / np.abs(Phi).max(axis=0, initial=1e-300)
            break
        k = min(2 * k, nf - 2)
    T = np.zeros((nf + nb, nb + lam.size))
    T[:nf, :nb] = Psi
    T[nf:, :nb] = np.eye(nb)
    T[:nf, nb:] = Phi
    return Kt, Mt, T, np.sqrt(np.clip(lam, 0.0, None)) / (2.0 * np.pi)


def _centroid_map(fem, M_full) -> np.ndarray:
    """(3, ndof): the mass-weighted rigid motion (ux, uy, theta) at the centroid."""
    n = fem.nodes.shape[1]
    ex, ey = np.zeros(2 * n), np.zeros(2 * n)
    ex[0::2], ey[1::2] = 1.0, 1.0
    mass = float(ex @ (M_full @ ex))
    X, Y = np.zeros(2 * n), np.zeros(2 * n)
    X[0::2], Y[1::2] = fem.nodes[0], fem.nodes[1]
    c = np.array([ex @ (M_full @ X), ey @ (M_full @ Y)]) / mass
    rot = np.zeros(2 * n)
    rot[0::2] = -(fem.nodes[1] - c[1])
    rot[1::2] = fem.nodes[0] - c[0]
    S = np.vstack([M_full @ ex / mass, M_full @ ey / mass,
                   M_full @ rot / float(rot @ (M_full @ rot))])
    return S


def body_fem(spec, body, faces, points=(), divisions: float | None = None):
    """(PlaneFem, RigidFaces, h_max, faces): the meshed body (its outline and its hinges'
    stubs) with its faces rigid (the hinges' at their cuts) and its clamp held; the faces
    in the order given, the clamp left out."""
    from .bodymesh import mesh_body

    E, nu = effective_modulus(spec.material, spec.plane)
    divisions = float(MESH_DIVISIONS if divisions is None else divisions)
    p, t, h_max, cut = mesh_body(spec, body, faces, list(points), divisions)
    fem = plane.plane_fem(p, t, E, nu, spec.plate_thickness, spec.material.density)
    rf, masters = plane.face_constraints(fem, cut, 1e-6 * h_max)
    return fem, rf, h_max, masters


def _own_nodes(body, nodes, h_max: float) -> np.ndarray:
    """The nodes inside the body's own outline (or on it): the stubs are the hinges', whose
    stress check covers them (and their cut's rigid face is singular at its ends)."""
    from ..fem2d.outline import inside_polygon, polygon_distance

    poly = np.asarray(body.outline, float)
    return inside_polygon(nodes, poly) | (polygon_distance(nodes, poly) < 1e-9 * h_max)


def _build(spec, body, faces, points: dict, divisions: float) -> dict:
    fem, rf, h_max, masters = body_fem(spec, body, faces, points.values(), divisions)
    Kt, Mt, T, freqs = _constraint_and_modes(fem, rf, spec.body_modes_below)
    K = T.T @ (Kt @ T)
    M = T.T @ (Mt @ T)
    field = np.asarray(rf.P @ T)
    out = {name: plane.point_map(fem, q) @ field for name, q in points.items()}
    out["centroid"] = _centroid_map(fem, fem.M) @ field
    stress = plane.nodal_stress(fem, field)[:, _own_nodes(body, fem.nodes, h_max)]
    ends = np.array([[f.a, f.b] for f in masters])
    return dict(K=0.5 * (K + K.T), M=0.5 * (M + M.T), mode_frequencies=freqs, field=field,
                face_ends=ends,
                stress=stress, nodes=fem.nodes, p=fem.basis.mesh.p, t=fem.basis.mesh.t,
                **{f"point:{k}": v for k, v in out.items()})


def _key(spec, body, faces, points, divisions) -> str:
    E, nu = effective_modulus(spec.material, spec.plane)
    from . import bodymesh, stubs as stub_rules

    def shape(h):
        x = np.linspace(0.0, h.profile.length, 257)
        return np.asarray(h.profile.t(x)).tolist()

    stubs = [(h.name, h.bodies.index(body.name), stub_rules.cuts(h.profile),
              h.start.tolist(), h.direction.tolist(), h.profile.length, shape(h))
             for h in spec.hinges if body.name in h.bodies]
    blob = json.dumps(dict(
        v=_VERSION, outline=np.asarray(body.outline).tolist(), stubs=stubs,
        faces=[(f.role, f.a.tolist(), f.b.tolist()) for f in faces],
        points=sorted((k, np.asarray(v).tolist()) for k, v in points.items()),
        E=E, nu=nu, rho=spec.material.density, w=spec.plate_thickness,
        cut=spec.body_modes_below, divisions=divisions, face=bodymesh.FACE_DIVISIONS,
        sag=stub_rules.STUB_SAG), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:24]


def elastic_body(spec, body, points: dict | None = None,
                 divisions: float | None = None) -> ElasticBody:
    """The reduced model of ``body`` of a validated mechanism; ``points``: name -> (2,) [m]
    whose motion is wanted (the outputs on the body); ``divisions``: the mesh
    (MESH_DIVISIONS by default)."""
    from ..diskcache import load_npz, save_npz
    from ..hinge.fem import cache_dir

    divisions = float(MESH_DIVISIONS if divisions is None else divisions)
    faces = body_faces(spec, body)
    points = dict(points or {})
    key = _key(spec, body, faces, points, divisions)
    where = cache_dir()
    path = where / "bodies" / f"{key}.npz" if where is not None else None
    data = load_npz(path)
    if data is None or not _ENTRY.issubset(data):
        data = _build(spec, body, faces, points, divisions)
        save_npz(path, data)
    pts = {k.split(":", 1)[1]: v for k, v in data.items() if k.startswith("point:")}
    masters = [f for f in faces if f.role != "clamp"]
    masters = [replace(f, a=ends[0], b=ends[1]) for f, ends in zip(masters, data["face_ends"])]
    return ElasticBody(body.name, tuple(masters), data["K"],
                       data["M"], data["mode_frequencies"], pts, data["field"], data["stress"],
                       data["nodes"], data["p"], data["t"])
