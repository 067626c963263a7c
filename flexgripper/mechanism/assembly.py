"""Assembly of a described mechanism into M, K, B and its input and output maps (paper eq. 1).

Degrees of freedom (all in the global frame, SI): the bodies' (see below) and (x, y, theta)
of every interior segment node of every hinge.

- Elastic bodies (the default): each body's faces, 3 each (a hinge's end node is the face
  at its cut, the actuator pushes through its face), and its fixed-interface modes; the
  body adds its condensed K and M (``elastic.py``), grounded ones too (only the clamp is
  held). A hinge's segments span the piece between its cuts (``stubs.py``).
- Rigid bodies: (x, y, theta) of every body that is not grounded, at its centroid. The two
  end nodes of a hinge are attached rigidly to their bodies (their motion is the body's
  rigid motion at that point); grounded bodies carry none.

A segment k of a hinge, between nodes a and b, has the compliance C_k of its end relative to
its start under loads at its end (hinge model, paper Fig. 1); its strain energy is
(1/2) d^T C_k^-1 d with d = u_b - Psi_k u_a in the hinge frame, Psi_k carrying a rigid motion
of node a to node b. Its mass is either consistent (ux, uy, theta interpolated linearly
between a and b, so that a rigid motion carries exactly the segment's mass and inertia) or
lumped at its ends (paper eq. 3-4 per node). Rigid bodies add diag(m, m, I) at their
centroid.

The assembled :class:`Model` is immutable (arrays are read-only) and cheap to share: the
simulator keeps its state elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..hinge import beam
from ..hinge.model import HingeModel, Segments, hinge_model, segment_transfer
from .description import AXES, MechanismSpec
from .spec import MAX_DAMPING_RATIO
from .geometry import point_force, rigid_transfer, rotation
from . import stubs

__all__ = ["Model", "HingeInfo", "assemble", "AXES"]


@dataclass(frozen=True)
class HingeInfo:
    """One hinge in the assembled model.

    deflection (3, n): (ux, uy, theta) of its second end relative to its first, in the hinge
    frame (x along the hinge), from the DOF vector; load (3, n): the load (Fx, Fy, Mz) the
    second body applies to the hinge at its end, in the hinge frame.
    """

    name: str
    model: HingeModel
    segments: Segments
    start: np.ndarray
    direction: np.ndarray
    bodies: tuple
    node_dofs: np.ndarray            # (n+1, 3, ndof) global node motion from the DOFs
    deflection: np.ndarray
    load: np.ndarray


def _readonly(a):
    a = np.asarray(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Model:
    """Everything fixed about one device: matrices, maps and names (SI units)."""

    spec: MechanismSpec
    dof_names: tuple
    M: np.ndarray
    K: np.ndarray
    B: np.ndarray                    # damping
    input_matrix: np.ndarray         # (ndof, nact): generalised force per unit command
    actuator_names: tuple
    force_limits: np.ndarray         # (nact, 2): the commands' limits [N], or [V] for a stack
    outputs: dict                    # name -> (3, ndof): (ux, uy, theta) of the point
    hinges: tuple                    # HingeInfo
    body_dofs: dict                  # name -> (3, ndof): motion of the body at its centroid
    frequencies: np.ndarray          # natural frequencies [Hz], ascending
    modes: np.ndarray                # (ndof, ndof) mass-normalised mode shapes (columns)
    damping_ratios: np.ndarray       # one per mode
    damping_info: dict = field(default_factory=dict)
    #: body name -> (ElasticBody, its DOF indices); empty with body_model rigid
    elastic: dict = field(default_factory=dict)
    #: (ndof, nact): generalised force of a unit force along each actuator (its travel is
    #: the transpose times u); the input matrix with a stack's k d per volt taken out
    actuator_matrix: np.ndarray | None = None
    #: (nact,): each stack's stiffness in series [N/m], 0 for a force actuator
    series_stiffness: np.ndarray | None = None

    @property
    def units(self) -> tuple:
        """Each actuator's command unit: N (a force) or V (a piezo stack)."""
        return tuple(a.unit for a in self.spec.actuators)

    @property
    def gains(self) -> np.ndarray:
        """(nact,): each actuator's force per unit command: 1 N/N, a stack's k d [N/V]."""
        return np.array([1.0 if a.stack is None else a.stack.gain for a in self.spec.actuators])

    @property
    def stacks(self) -> bool:
        """Whether the actuators are piezo stacks (driven in volts)."""
        return any(a.stack is not None for a in self.spec.actuators)

    @property
    def ndof(self) -> int:
        return len(self.dof_names)

    @property
    def omegas(self) -> np.ndarray:
        return 2.0 * math.pi * self.frequencies

    def output(self, name: str) -> np.ndarray:
        if name not in self.outputs:
            raise InputError([f"output: no output named {name!r} (outputs: "
                              f"{', '.join(self.outputs)})"])
        return self.outputs[name]

    @property
    def controlled(self) -> np.ndarray:
        """Row (ndof,) of the controlled output (point C along its axis)."""
        name, axis = self.spec.controlled_output
        return self.outputs[name][axis]

    def hinge(self, name: str) -> HingeInfo:
        for h in self.hinges:
            if h.name == name:
                return h
        raise InputError([f"hinge: no hinge named {name!r}"])


def _node_motion(ndof: int, index: dict, body_names_grounded: set, body_centroid: dict,
                 body: str | None, point, node_slot: int | None) -> np.ndarray:
    S = np.zeros((3, ndof))
    if node_slot is not None:
        S[:, node_slot:node_slot + 3] = np.eye(3)
    elif body not in body_names_grounded:
        k = index[body]
        S[:, k:k + 3] = rigid_transfer(body_centroid[body], point)
    return S


def _segment_mass(ints: np.ndarray, lumped: bool) -> np.ndarray:
    """6x6 local mass of a segment on [u_a; u_b] from its shape integrals (2, 3)."""
    (mt_aa, mt_ab, mt_bb), (mr_aa, mr_ab, mr_bb) = ints
    m = np.zeros((6, 6))
    for comp, (aa, ab, bb) in ((0, (mt_aa, mt_ab, mt_bb)), (1, (mt_aa, mt_ab, mt_bb)),
                               (2, (mr_aa, mr_ab, mr_bb))):
        if lumped:
            m[comp, comp] = aa + ab
            m[3 + comp, 3 + comp] = ab + bb
        else:
            m[comp, comp], m[comp, 3 + comp] = aa, ab
            m[3 + comp, comp], m[3 + comp, 3 + comp] = ab, bb
    return m


def _damping(spec: MechanismSpec, omegas: np.ndarray, M: np.ndarray, K: np.ndarray,
             modes: np.ndarray):
    d = spec.damping
    where = spec.source_path or None
    if d.model == "modal":
        ratios = np.array([d.ratios[min(i, len(d.ratios) - 1)] for i in range(omegas.size)])
        MP = M @ modes
        B = MP @ np.diag(2.0 * ratios * omegas) @ MP.T
        return B, ratios, {"model": "modal", "ratios": list(d.ratios)}
    if d.frequencies is not None:
        w1, w2 = 2.0 * math.pi * np.asarray(d.frequencies)
        basis = f"at {d.frequencies[0]:g} Hz and {d.frequencies[1]:g} Hz"
    else:
        i, j = d.modes
        if max(i, j) > omegas.size:
            raise InputError([f"damping.modes: the model has only {omegas.size} modes"],
                             where=where)
        w1, w2 = omegas[i - 1], omegas[j - 1]
        basis = f"at modes {i} and {j} ({w1 / 2 / math.pi:.6g} Hz, {w2 / 2 / math.pi:.6g} Hz)"
    z1, z2 = d.ratios
    fit = "damping.frequencies" if d.frequencies is not None else "damping.modes"
    # paper eq. 6 at two frequencies: zeta = alpha/(2 w) + beta w/2
    try:
        alpha, beta = np.linalg.solve(np.array([[0.5 / w1, 0.5 * w1], [0.5 / w2, 0.5 * w2]]),
                                      np.array([z1, z2]))
    except np.linalg.LinAlgError:         # (two modes of the same frequency)
        alpha = beta = math.nan
    if not (math.isfinite(alpha) and math.isfinite(beta)):
        raise InputError([f"{fit}: no finite Rayleigh coefficients fit the ratios {basis}; "
                          f"choose them further apart"], where=where)
    ratios = alpha / (2.0 * omegas) + beta * omegas / 2.0
    if np.any(ratios < 0):
        raise InputError([f"damping: Rayleigh coefficients alpha = {alpha:.4g} 1/s, beta = "
                          f"{beta:.4g} s give negative damping to some modes; choose other "
                          f"ratios or frequencies"], where=where)
    if ratios[0] > MAX_DAMPING_RATIO:     # (frequencies far from the device's modes)
        raise InputError([f"{fit}: Rayleigh coefficients alpha = {alpha:.4g} 1/s, beta = "
                          f"{beta:.4g} s {basis} damp the first mode "
                          f"({omegas[0] / 2 / math.pi:.6g} Hz) at a ratio of {ratios[0]:.3g}, "
                          f"above {MAX_DAMPING_RATIO:g}: fit at frequencies near the device's "
                          f"modes"], where=where)
    return alpha * M + beta * K, ratios, {"model": "rayleigh", "alpha": float(alpha),
                                          "beta": float(beta), "ratios": [z1, z2],
                                          "basis": basis}


class _Layout:
    """Where each body's motion lives among the DOFs.

    Rigid bodies: (x, y, theta) at the centroid of each body that is not grounded. Elastic
    bodies: the (Ux, Uy, theta) of each face's centre and the body's fixed-interface modes
    (grounded ones too: only their clamp is held)."""

    def __init__(self, spec: MechanismSpec, progress=None):
        self.spec = spec
        self.names, self.index, self.elastic = [], {}, {}
        self.grounded = {b.name for b in spec.bodies if b.grounded}
        self.centroid = {b.name: b.centroid for b in spec.bodies}
        if spec.body_model == "elastic":
            self._elastic_bodies(progress)
        else:
            for b in spec.bodies:
                if not b.grounded:
                    self.index[b.name] = self._add([f"{b.name}.{a}" for a in AXES])

    def _add(self, names) -> int:
        k = len(self.names)
        self.names += names
        return k

    def _elastic_bodies(self, progress) -> None:
        from .elastic import elastic_body

        spec = self.spec
        for i, b in enumerate(spec.bodies):
            pts = {o.name: o.point for o in spec.outputs if o.body == b.name}
            try:
                eb = elastic_body(spec, b, pts)
            except ValueError as exc:         # an outline the mesher cannot cut into pieces
                raise InputError([f"bodies[{i}].outline: body {b.name!r} cannot be meshed "
                                  f"for its elastic model ({exc}): check its points, or use "
                                  f"body_model: rigid"]) from None
            k = self._add([f"{b.name}.{f.label}.{a}" for f in eb.faces for a in AXES]
                          + [f"{b.name}.mode{j + 1}" for j in range(eb.modes)])
            self.elastic[b.name] = (eb, np.arange(k, k + eb.size))
            if progress is not None:
                progress(i + 1, len(spec.bodies))

    def face_slot(self, body: str, name: str, role: str) -> int:
        eb, slots = self.elastic[body]
        j = next(j for j, f in enumerate(eb.faces) if f.name == name and f.role == role)
        return int(slots[3 * j])

    def end_node(self, n: int, body: str, hinge: str, point) -> np.ndarray:
        """(3, n): a hinge end's motion: its body's face, or the rigid body at that point."""
        if body in self.elastic:
            return _node_motion(n, {}, set(), {}, None, point,
                                self.face_slot(body, hinge, "hinge"))
        return _node_motion(n, self.index, self.grounded, self.centroid, body, point, None)

    def point(self, n: int, body: str, name: str, point) -> np.ndarray:
        """(3, n): the motion of a named point of a body (an output, or 'centroid')."""
        if body in self.elastic:
            eb, slots = self.elastic[body]
            S = np.zeros((3, n))
            S[:, slots] = eb.points[name]
            return S
        return _node_motion(n, self.index, self.grounded, self.centroid, body, point, None)

    def add_bodies(self, M: np.ndarray, K: np.ndarray) -> None:
        for b in self.spec.bodies:
            if b.name in self.elastic:
                eb, slots = self.elastic[b.name]
                K[np.ix_(slots, slots)] += eb.K
                M[np.ix_(slots, slots)] += eb.M
            elif not b.grounded:
                k = self.index[b.name]
                M[k:k + 3, k:k + 3] += np.diag([b.mass, b.mass, b.inertia])

    def force(self, n: int, act, body: str, role: str) -> np.ndarray:
        """(n,): generalised force of a unit actuator force on ``body`` (action or reaction):
        on its face (elastic) or its centroid (rigid)."""
        g = np.zeros(n)
        if body in self.elastic:
            eb, _ = self.elastic[body]
            face = next(f for f in eb.faces if f.name == act.name and f.role == role)
            k = self.face_slot(body, act.name, role)
            g[k:k + 3] = point_force(face.centre, act.point, act.direction)
        elif body not in self.grounded:
            k = self.index[body]
            g[k:k + 3] = point_force(self.centroid[body], act.point, act.direction)
        return g


def _hinge_info(spec: MechanismSpec, layout: _Layout, h, node_slots, M, K) -> HingeInfo:
    """Add one hinge's segments to M and K; its maps. With elastic bodies the hinge's end
    stubs are theirs (``stubs``): the segments span the piece between the cuts, and the load
    at the last cut is carried to the hinge's end for its stress check."""
    n = K.shape[0]
    try:
        hm = hinge_model(h.profile, spec.plate_thickness, spec.material, spec.hinge_method,
                         spec.plane)
    except InputError as exc:             # (a slender profile, a FEM too large): which hinge
        i = spec.hinges.index(h)
        raise InputError([f"hinges[{i}] ({h.name}): {p}" for p in exc.problems],
                         where=spec.source_path or None) from None
    L = h.profile.length
    x0, x1 = (0.0, L)
    if spec.body_model == "elastic":
        a0, a1 = stubs.cuts(h.profile)
        x0, x1 = a0, L - a1
    seg = hm.segments(h.segments, x0, x1)
    R = rotation(h.direction)
    nodes = []
    for j, x in enumerate(seg.x_bounds):
        point = h.start + x * h.direction
        if j in (0, h.segments):
            nodes.append(layout.end_node(n, h.bodies[0 if j == 0 else 1], h.name, point))
        else:
            nodes.append(_node_motion(n, {}, set(), {}, None, point, node_slots[j - 1]))
    local = [R @ S for S in nodes]
    ints = beam.shape_integrals(h.profile, spec.plate_thickness, spec.material.density,
                                seg.x_bounds)
    G_last = None
    for k in range(h.segments):
        Lk = seg.x_bounds[k + 1] - seg.x_bounds[k]
        G = local[k + 1] - rigid_transfer((0.0, 0.0), (Lk, 0.0)) @ local[k]
        Kk = seg.stiffness[k]
        K += G.T @ Kk @ G
        Gm = np.vstack([local[k], local[k + 1]])
        M += Gm.T @ _segment_mass(ints[k], spec.mass_model == "lumped") @ Gm
        G_last = (Kk, G)
    deflection = local[-1] - rigid_transfer((0.0, 0.0), (x1 - x0, 0.0)) @ local[0]
    to_end = np.linalg.inv(segment_transfer(L, x1))      # the section's load -> the end's
    return HingeInfo(h.name, hm, seg, h.start, h.direction, h.bodies,
                     _readonly(np.array(nodes)), _readonly(deflection),
                     _readonly(to_end @ G_last[0] @ G_last[1]))


def assemble(spec: MechanismSpec, progress=None) -> Model:
    """Build the model of a validated mechanism (progress: called (done, total))."""
    steps = len(spec.hinges) + (len(spec.bodies) if spec.body_model == "elastic" else 0)
    layout = _Layout(spec, None if progress is None else (lambda i, _: progress(i, steps)))
    node_slots = [[layout._add([f"{h.name}.node{j}.{a}" for a in AXES])
                   for j in range(1, h.segments)] for h in spec.hinges]
    names = layout.names
    n = len(names)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    layout.add_bodies(M, K)
    hinges = []
    for hi, h in enumerate(spec.hinges):
        hinges.append(_hinge_info(spec, layout, h, node_slots[hi], M, K))
        if progress is not None:
            progress(steps - len(spec.hinges) + hi + 1, steps)
    K = 0.5 * (K + K.T)
    M = 0.5 * (M + M.T)
    _check_stiff(K, names)

    Bu = np.zeros((n, len(spec.actuators)))
    for a, act in enumerate(spec.actuators):
        Bu[:, a] += layout.force(n, act, act.body, "actuator")
        if act.reaction_body is not None:
            Bu[:, a] -= layout.force(n, act, act.reaction_body, "reaction")
    Ku, Bv = _stacks(spec, Bu)
    K = K + Ku
    body_dofs = {b.name: _readonly(layout.point(n, b.name, "centroid", b.centroid))
                 for b in spec.bodies}
    outputs = {o.name: _readonly(layout.point(n, o.body, o.name, o.point))
               for o in spec.outputs}

    from scipy.linalg import eigh

    lam, modes = eigh(K, M)
    lam = np.clip(lam, 0.0, None)
    omegas = np.sqrt(lam)
    B, ratios, info = _damping(spec, omegas, M, K, modes)
    return Model(spec, tuple(names), _readonly(M), _readonly(K), _readonly(0.5 * (B + B.T)),
                 _readonly(Bv), tuple(a.name for a in spec.actuators),
                 _readonly(np.array([[a.force_min, a.force_max] for a in spec.actuators])),
                 outputs, tuple(hinges), body_dofs, _readonly(omegas / (2.0 * math.pi)),
                 _readonly(modes), _readonly(ratios), info,
                 {k: (eb, _readonly(slots)) for k, (eb, slots) in layout.elastic.items()},
                 _readonly(Bu), _readonly(np.array([0.0 if a.stack is None else a.stack.stiffness
                                                   for a in spec.actuators])))


def _stacks(spec: MechanismSpec, Bu: np.ndarray):
    """What the piezo stacks add: the stiffness k b b^T of each between its point and its
    reaction body (b its unit-force column), and the input matrix in volts, each stack's
    column k d b (its blocked force per effective volt; flexgripper.piezo.stack)."""
    Ku = np.zeros((Bu.shape[0], Bu.shape[0]))
    Bv = Bu.copy()
    for a, act in enumerate(spec.actuators):
        if act.stack is not None:
            b = Bu[:, a]
            Ku += act.stack.stiffness * np.outer(b, b)
            Bv[:, a] = act.stack.gain * b
    return Ku, Bv


def _check_stiff(K: np.ndarray, names) -> None:
    """A mechanism in the kinematic sense (a free motion) makes K singular: name the motion."""
    d = np.sqrt(np.abs(np.diag(K)))
    if np.all(d > 0):
        Ks = K / np.outer(d, d)            # Jacobi scaling: the test does not depend on units
        w, V = np.linalg.eigh(Ks)
        if w[0] > 1e-13:
            return
        v = V[:, 0]
    else:
        v = (np.diag(K) == 0).astype(float)
    top = np.argsort(-np.abs(v))[:3]
    dofs = ", ".join(names[i] for i in top)
    raise InputError([f"the mechanism can move without deforming any hinge (zero stiffness, "
                      f"largest along {dofs}): it is a mechanism, not a structure"])
