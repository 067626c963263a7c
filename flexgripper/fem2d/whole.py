"""The independent FEM of the whole one-piece outline: bodies and hinges as one plate.

The assembled model (``mechanism.assembly``) joins hinge FEMs and body FEMs through rigid
faces at the hinge ends. The real device has no such faces: it is cut from one plate. This
module meshes that plate whole (``fem2d.outline``: the bodies' outlines and the hinges'
profiles fused, graded from the necks), solves it with P2 plane-stress triangles
(``fem2d.plane``; E', nu' of the mechanism's ``plane``, its plate thickness and density)
and reports the figures the assembled model predicts, so that the two can be compared and
the error of the hinge-end idealisation measured.

Boundary conditions are the assembled model's, and only those: the grounded body is held
along its clamp face; each actuator pushes its body through a rigid face (the actuator
face) and, when it has a reaction body, pushes that body back through the reaction face
(``mechanism.faces``). There are no rigid faces at the hinge ends.

Per unit force of each actuator: every output point's (ux, uy, theta), the input
displacement (the work-conjugate motion of the actuator faces along the actuator
direction, the action's minus the reaction's; across actuators the compliance matrix,
symmetric by Maxwell-Betti), the input stiffness, the amplification (controlled output
over input), the peak von Mises stress in each hinge and each body and the force that
first yields each hinge. The first modes come from the same K, M and constraints (the
actuator faces rigid, their centres free), with each mode's share of the controlled
output's static gain under actuator 0: (c phi)(phi b) / omega^2 / gain.

Results are cached as JSON under ``cache_dir()/whole/``, keyed by the mechanism's geometry,
material, the level and the code that computes them. ``converged`` runs a refinement
sequence and extrapolates (Richardson) where it is monotone.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from dataclasses import asdict, dataclass, field

import numpy as np

from . import outline, plane
from ..diskcache import load_text, save_text
from ..hinge.fem import _richardson, cache_dir
from ..materials import effective_modulus
from ..mechanism.faces import body_faces
from ..mechanism.geometry import point_force

__all__ = ["WholeResult", "WholeConvergence", "solve_whole", "converged", "MODES", "LEVELS",
           "ORDERS"]

_VERSION = "whole-1"
#: modes computed by default
MODES = 6
#: the default refinement sequence
LEVELS = (1, 2, 4, 8)
#: nodes within this many hinge end thicknesses of a sharp corner where a hinge meets its
#: body are left out of the hinge's peak stress (the corner is singular; a notch that
#: meets its body tangentially has no corner and keeps every node)
CORNER = 0.25
#: observed orders (in h) for which a Richardson estimate is given: below, the differences
#: barely shrink and the estimate is all noise; above, they vanish by chance (a peak on the
#: same node)
ORDERS = (0.5, 6.0)


@dataclass(frozen=True)
class WholeResult:
    """One level's solution, SI units, per unit force [N] of each actuator (columns or the
    last axis in ``actuators`` order).

    outputs: name -> (3, nact) (ux [m/N], uy [m/N], theta [rad/N]) of each output point.
    compliance: (nact, nact) input displacement of actuator i under a unit force of j [m/N].
    gain: (nact,) the controlled output (``spec.controlled_output``) per unit force.
    frequencies [Hz], modal_share: the first modes and their shares of gain[0].
    stress: part name (hinges, then bodies) -> (nact,) peak von Mises [Pa/N];
    peak_at: part -> (nact, 2) where that peak is [m].
    """

    level: float
    elements: int
    dofs: int
    seconds: float
    actuators: tuple
    outputs: dict
    compliance: np.ndarray
    gain: np.ndarray
    frequencies: np.ndarray
    modal_share: np.ndarray
    stress: dict
    peak_at: dict
    hinges: tuple
    yield_strength: float
    cached: bool = field(default=False, compare=False)

    @property
    def input_displacement(self) -> np.ndarray:
        return np.diag(self.compliance).copy()

    @property
    def input_stiffness(self) -> np.ndarray:
        return 1.0 / self.input_displacement

    @property
    def amplification(self) -> np.ndarray:
        return self.gain / self.input_displacement

    @property
    def yield_force(self) -> dict:
        """hinge -> (nact,) the actuator force [N] that brings the hinge to yield."""
        return {h: self.yield_strength / self.stress[h] for h in self.hinges}

    def figures(self) -> dict:
        """Every scalar figure by name ('C.ux/piezo', 'input/piezo', 'f1', ...)."""
        out = {}
        for a, act in enumerate(self.actuators):
            for name, u in self.outputs.items():
                out[f"{name}.ux/{act}"], out[f"{name}.uy/{act}"] = u[0, a], u[1, a]
            out[f"input/{act}"] = self.compliance[a, a]
            out[f"stiffness/{act}"] = self.input_stiffness[a]
            out[f"gain/{act}"] = self.gain[a]
            out[f"amplification/{act}"] = self.amplification[a]
            for part, s in self.stress.items():
                out[f"stress.{part}/{act}"] = s[a]
            for h, f in self.yield_force.items():
                out[f"yield_force.{h}/{act}"] = f[a]
        for i, f in enumerate(self.frequencies):
            out[f"f{i + 1}"] = f
        return {k: float(v) for k, v in out.items()}

    def to_json(self) -> str:
        d = asdict(self)
        d.pop("cached")
        return json.dumps(d, default=lambda a: np.asarray(a).tolist())

    @classmethod
    def from_json(cls, text: str) -> "WholeResult":
        d = json.loads(text)
        arr = {k: np.array(v) for k, v in d.items()
               if k in ("compliance", "gain", "frequencies", "modal_share")}
        return cls(d["level"], d["elements"], d["dofs"], d["seconds"], tuple(d["actuators"]),
                   {k: np.array(v) for k, v in d["outputs"].items()},
                   stress={k: np.array(v) for k, v in d["stress"].items()},
                   peak_at={k: np.array(v) for k, v in d["peak_at"].items()},
                   hinges=tuple(d["hinges"]), yield_strength=d["yield_strength"],
                   cached=True, **arr)


def _constraints(spec, fem):
    """The rigid actuator and reaction faces and the clamp: (RigidFaces, faces in order)."""
    faces = [f for b in spec.bodies for f in body_faces(spec, b)
             if f.role in ("actuator", "reaction", "clamp")]
    return plane.face_constraints(fem, faces, 1e-9 * float(np.ptp(fem.nodes, axis=1).max()))


def _loads(spec, rf, masters) -> np.ndarray:
    """(nr, nact): the generalised force of a unit force of each actuator on the reduced
    coordinates [u_free; faces' (Ux, Uy, theta)], applied at the actuator's point as the
    assembled model does (``assembly._Layout.force``)."""
    B = np.zeros((rf.nfree + 3 * rf.nfaces, len(spec.actuators)))
    for a, act in enumerate(spec.actuators):
        for role, sign in (("actuator", 1.0), ("reaction", -1.0)):
            j = next((j for j, f in enumerate(masters) if f.name == act.name and f.role == role),
                     None)
            if j is not None:
                k = rf.nfree + 3 * j
                B[k:k + 3, a] += sign * point_force(masters[j].centre, act.point, act.direction)
    return B


def eigen(Kt, Mt, lu, count: int):
    """(lam (count,), V): the first ``count`` eigenpairs of Kt v = lam Mt v, shift-invert
    about 0 with the factorised Kt, mass-normalised."""
    from scipy.sparse.linalg import LinearOperator, eigsh

    count = min(count, Kt.shape[0] - 2)
    inv = LinearOperator(Kt.shape, matvec=lu.solve, dtype=float)
    lam, V = eigsh(Kt, k=count, M=Mt, sigma=0.0, which="LM", OPinv=inv,
                   v0=plane.eigsh_start(Kt.shape[0]))
    order = np.argsort(lam)
    lam, V = np.clip(lam[order], 0.0, None), V[:, order]
    return lam, V / np.sqrt(np.einsum("ij,ij->j", V, Mt @ V))


def _modes(Kt, Mt, lu, c, b, gain, count):
    """The first ``count`` frequencies [Hz] and each mode's share of the static gain."""
    lam, V = eigen(Kt, Mt, lu, count)
    share = (c @ V) * (V.T @ b) / lam / gain if gain != 0 else np.full(lam.size, math.nan)
    return np.sqrt(lam) / (2.0 * math.pi), share


def _corners(spec):
    """(k, 3): the sharp corners where a hinge meets its body (x, y, exclusion radius): a
    face end strictly inside its body's edge, where the notch does not meet the edge
    tangentially (its surface more than 2 degrees off the edge)."""
    out = []
    for h in spec.hinges:
        faces = outline.hinge_end_faces(spec, h)
        L = h.profile.length
        for k, (x0, x1) in enumerate(((0.0, 1e-6 * L), (L, L - 1e-6 * L))):
            slope = abs(float(h.profile.t(x1) - h.profile.t(x0))) / (2e-6 * L)
            if slope > 1.0 / math.tan(math.radians(2.0)):
                continue
            body = spec.body(h.bodies[k])
            verts = np.asarray(body.outline, float)
            radius = CORNER * float(h.profile.t(x0))
            for q in (faces[k].a, faces[k].b):
                if np.hypot(*(verts - q).T).min() > 1e-9 * L:
                    out.append((q[0], q[1], radius))
    return np.array(out).reshape(-1, 3)


def _part_nodes(fem, regions):
    """The P2 nodes of each part (hinges, then bodies): those of its triangles."""
    from skfem import ElementTriP2

    dofs = fem.basis.with_element(ElementTriP2()).element_dofs        # (6, elements)
    mesh = fem.basis.mesh
    label = regions(mesh.p[:, mesh.t].mean(axis=1))
    return [np.unique(dofs[:, label == i]) for i in range(len(regions.names))]


def _peaks(spec, fem, U, regions, parts, corners):
    """Peak von Mises per part and actuator [Pa/N] and where, from the nodal stresses."""
    nu_strain = spec.material.poisson_ratio if spec.plane == "strain" else None
    vm = plane.von_mises(plane.nodal_stress(fem, U), nu_strain)       # (N, nact)
    keep = np.ones(fem.nodes.shape[1], dtype=bool)
    for x, y, r in corners:
        keep &= np.hypot(fem.nodes[0] - x, fem.nodes[1] - y) > r
    stress, where = {}, {}
    for name, kind, nodes in zip(regions.names, regions.kinds, parts):
        if kind == "hinge":
            nodes = nodes[keep[nodes]]
        k = np.argmax(vm[nodes], axis=0)
        stress[name] = vm[nodes[k], np.arange(vm.shape[1])]
        where[name] = fem.nodes[:, nodes[k]].T
    return stress, where


def _point_maps(spec, fem) -> dict:
    """Output name -> (3, ndof): (ux, uy) interpolated at the point and theta, the rigid
    fit to the nodes of the elements around it (``plane.point_map``: connected material
    only, never across the slot between the jaws)."""
    return {o.name: plane.point_map(fem, o.point) for o in spec.outputs}


@dataclass(frozen=True)
class Level:
    """One level's plate, solved for the unit forces: the FEM, its constraints (u = P x),
    the reduced K, M and the factorised K, the loads B and their solution X."""

    fem: plane.PlaneFem
    regions: object
    P: object
    Kt: object
    Mt: object
    lu: object
    B: np.ndarray
    X: np.ndarray


def solve_level(spec, level) -> Level:
    """Mesh the whole plate at ``level``, constrain it as the model is, and solve the unit
    forces of every actuator (shared by the figures and by ``fields``' pictures)."""
    from scipy.sparse.linalg import splu

    from . import mesher

    polys, size, points, regions = outline.pieces(spec, level)
    p, t = mesher.mesh_domain(polys, size, points)
    E, nu = effective_modulus(spec.material, spec.plane)
    fem = plane.plane_fem(p, t, E, nu, spec.plate_thickness, spec.material.density)
    rf, masters = _constraints(spec, fem)
    P = rf.P
    Kt = (P.T @ fem.K @ P).tocsc()
    B = _loads(spec, rf, masters)
    lu = splu(Kt)
    return Level(fem, regions, P, Kt, (P.T @ fem.M @ P).tocsc(), lu, B, lu.solve(B))


def _compute(spec, level, modes: int) -> WholeResult:
    start = time.perf_counter()
    s = solve_level(spec, level)
    fem, P, B, X = s.fem, s.P, s.B, s.X
    U = P @ X
    t = fem.basis.mesh.t
    regions = s.regions
    parts = _part_nodes(fem, regions)
    maps = _point_maps(spec, fem)
    name, axis = spec.controlled_output
    c = np.asarray(P.T @ maps[name][axis])
    gain = c @ X
    freqs, share = _modes(s.Kt, s.Mt, s.lu, c, B[:, 0], gain[0], modes)
    stress, where = _peaks(spec, fem, U, regions, parts, _corners(spec))
    return WholeResult(float(level), int(t.shape[1]), int(fem.ndof),
                       time.perf_counter() - start, tuple(a.name for a in spec.actuators),
                       {k: S @ U for k, S in maps.items()}, B.T @ X, gain, freqs, share,
                       stress, where, tuple(h.name for h in spec.hinges),
                       float(spec.material.yield_strength))


def _code_hash() -> str:
    """The sources that decide a result (a changed mesher or FEM is a new result)."""
    from . import mesher

    h = hashlib.sha256()
    for mod in (mesher, outline, plane):
        with open(mod.__file__, "rb") as f:
            h.update(f.read())
    with open(__file__, "rb") as f:
        h.update(f.read())
    return h.hexdigest()


def _key(spec, level, modes) -> str:
    E, nu = effective_modulus(spec.material, spec.plane)
    hinges = [dict(name=h.name, kind=h.profile.kind, params=h.profile.params,
                   t=np.asarray(h.profile.t(np.linspace(0, h.profile.length, 257))).tolist(),
                   position=h.position.tolist(), direction=h.direction.tolist(),
                   bodies=h.bodies) for h in spec.hinges]
    blob = dict(
        v=_VERSION, code=_code_hash(), level=float(level), modes=int(modes), E=E, nu=nu,
        nu0=spec.material.poisson_ratio, rho=spec.material.density, plane=spec.plane,
        yield_=spec.material.yield_strength, w=spec.plate_thickness, hinges=hinges,
        bodies=[(b.name, np.asarray(b.outline).tolist(), b.grounded,
                 None if b.clamp is None else np.asarray(b.clamp).tolist())
                for b in spec.bodies],
        actuators=[(a.name, a.body, a.point.tolist(), a.direction.tolist(), a.reaction_body)
                   for a in spec.actuators],
        outputs=[(o.name, o.body, o.point.tolist()) for o in spec.outputs],
        controlled=list(spec.controlled_output))
    return hashlib.sha256(json.dumps(blob, sort_keys=True).encode()).hexdigest()[:24]


def solve_whole(spec, level: float = 1, modes: int = MODES,
                use_cache: bool = True) -> WholeResult:
    """The whole plate of a validated mechanism at refinement ``level`` (1, 2, 4, ...: each
    halves the element size), cached on disk (``cached`` tells whether it came from there)."""
    where = cache_dir() if use_cache else None
    path = where / "whole" / f"{_key(spec, level, modes)}.json" if where is not None else None
    text = load_text(path)
    if text is not None:
        try:
            return WholeResult.from_json(text)
        except (ValueError, KeyError, TypeError):
            pass                   # a damaged entry is recomputed and rewritten
    result = _compute(spec, level, modes)
    save_text(path, result.to_json())
    return result


@dataclass(frozen=True)
class WholeConvergence:
    """A refinement sequence (coarse to fine) and what it says about the limit.

    change: figure -> |finest - previous| / scale (the finest value; for an output
    component, the output's whole displacement, so that a component zero by symmetry is not
    divided by round-off). extrapolated: Richardson's value from the last three levels where
    the differences shrink monotonically at an observed order within ORDERS, else nan;
    order: the observed order of convergence in h. converged: figure -> change < tol.
    """

    levels: tuple
    history: tuple
    change: dict
    extrapolated: dict
    order: dict
    tol: float

    @property
    def finest(self) -> WholeResult:
        return self.history[-1]

    @property
    def converged(self) -> dict:
        return {k: bool(v < self.tol) for k, v in self.change.items()}


def _scale(name, figures) -> float:
    """What a figure's change is measured against (see WholeConvergence.change)."""
    head, _, act = name.partition("/")
    if head.endswith((".ux", ".uy")):
        base = head.rsplit(".", 1)[0]
        return math.hypot(figures[f"{base}.ux/{act}"], figures[f"{base}.uy/{act}"])
    return abs(figures[name])


def converged(spec, levels=LEVELS, tol: float = 1e-3, progress=None, modes: int = MODES,
              use_cache: bool = True) -> WholeConvergence:
    """Solve the whole plate at each of ``levels`` (progress(k, n) after each one) and
    compare: each figure's relative change between the last two levels and, where the
    sequence is monotone, its Richardson extrapolation (refinement ratio 2 per level)."""
    history = []
    for k, level in enumerate(levels):
        history.append(solve_whole(spec, level, modes, use_cache))
        if progress is not None:
            progress(k + 1, len(levels))
    figs = [h.figures() for h in history]
    change, extra, order = {}, {}, {}
    for name in figs[-1]:
        seq = [f[name] for f in figs]
        scale = _scale(name, figs[-1])
        change[name] = (abs(seq[-1] - seq[-2]) / scale if len(seq) > 1 and scale > 0
                        else math.nan)
        value, q = _richardson(seq, 2.0)
        extra[name] = value if ORDERS[0] <= q <= ORDERS[1] else math.nan
        order[name] = q
    return WholeConvergence(tuple(levels), tuple(history), change, extra, order, float(tol))
