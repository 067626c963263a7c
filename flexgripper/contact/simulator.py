"""A simulated device with an object between its jaws: the engine's simulator plus contact.

With no object, or while no jaw can reach it within a step (a certified bound), a step is
the engine simulator's own (:class:`~flexgripper.dynamics.Simulator`), bit for bit. Else the
step runs through the pieces of the piecewise-linear system (:mod:`.system`): each piece in
closed form, every event (touch, parting, a Hertz grid crossing, stick to slip and back)
located inside the step (:mod:`.events`) and the step continued from it in the next piece.
The peaks inside a piece (the impact, the hinges' stress) are searched where a bound
allows a new one (:mod:`.peaks`).
Any step length stays exact, and nothing passes through the object.

Reported per jaw: the normal and tangential force on the object [N], the penetration [m],
the state, the peak contact pressure [Pa]; the object's pose; the peak normal force since
each touch (the impact); crush of the object and onset of yield at the jaw's surface.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .events import earliest_zero
from .law import normal_law
from .objects import ObjectSpec, placed
from .peaks import PEAK_TOLERANCE, piece_peaks
from .state import ContactState, JawContact, contact_state, friction_share, penetrations
from .system import ContactModel, PairMode

__all__ = ["ContactSimulator", "JawContact", "ContactState"]

#: events allowed in one step before it is refused as chattering
MAX_EVENTS = 20000
_PROBE = 1e-12                          # [s] after an event: which way a zero goes


class ContactSimulator:
    """The engine's :class:`Simulator` with an object that can be placed between the jaws
    (``place``), released from its holder, pulled on and removed."""

    def __init__(self, sim, jaws: tuple, material, plate_thickness: float):
        if not jaws:
            raise InputError(["jaws: the mechanism has no jaws (a 'jaws:' list of faces); "
                              "an object needs faces to touch"])
        self.sim, self.jaws = sim, tuple(jaws)
        self.material, self.plate = material, plate_thickness
        self.cm = None
        self.placed = False               # an object between the jaws (cm is its model)
        self.peak_grip = 0.0

    # the simulator's own interface, passed through ---------------------------------
    @property
    def engine(self):
        return self.sim.engine

    @property
    def time(self) -> float:
        return self.sim.time

    @property
    def command(self):
        return self.sim.command

    @property
    def peak_stress_ratio(self) -> float:
        return self.sim.peak_stress_ratio

    @property
    def yielded(self) -> bool:
        return self.sim.yielded

    @property
    def z(self) -> np.ndarray:
        """The engine simulator's state [q; v; f] (the contact loads are ``loads``)."""
        return self.sim.z

    @property
    def saturated(self):
        return self.sim.saturated

    def controlled(self) -> float:
        return float(self.output_vector()[self.sim.engine.controlled_index])

    def outputs(self):
        return self.sim.outputs(self.output_vector())

    def set_force(self, force):
        return self.sim.set_force(force)

    def check_force(self, force):
        return self.sim.check_force(force)

    def hold(self, applied, saturated) -> None:
        self.sim.hold(applied, saturated)

    def prepare(self, dt: float) -> None:
        self.sim.prepare(dt)

    def note_stress(self, ratio: float) -> None:
        self.sim.note_stress(ratio)

    def reset(self) -> None:
        self.sim.reset()
        if self.cm is not None:
            self._start(self.obj, self._holder_given)

    # objects -----------------------------------------------------------------------
    def default_position(self) -> np.ndarray:
        """The middle of the gap between the jaws' faces."""
        return np.mean([0.5 * (j.a + j.b) for j in self.jaws], axis=0)

    def place(self, obj: ObjectSpec, holder: bool = True) -> None:
        """Put ``obj`` between the jaws, at rest, where it says (or in the middle of the
        gap); refused, with the field, when it overlaps a jaw as they are now or is wider
        than the jaws open at their actuator's limit."""
        if obj.position is None:
            obj = placed(obj, self.default_position())
        cm = self._model(obj)
        x = self._x_now(cm)
        u = self._u(cm, np.zeros(2), np.zeros(cm.J))
        gaps = cm.gap0 + cm.Rx[0::2] @ x + cm.Ru[0::2] @ u
        problems = []
        for j, g in zip(self.jaws, gaps):
            if g < 0:
                problems.append(f"object.position: it would overlap jaw {j.name!r} by "
                                f"{-g * 1e6:.3g} um as the jaws are now (the contact law "
                                f"would start with a force of that penetration): open the "
                                f"jaws first, or place it elsewhere")
        widest = self._widest_opening(cm)
        if widest is not None and obj.size[0] > widest:
            problems.append(f"object.diameter: {obj.size[0] * 1e3:.4g} mm is wider than the "
                            f"jaws open ({widest * 1e3:.4g} mm at the actuators' force "
                            f"limits)")
        if problems:
            raise InputError(problems)
        self._start(obj, holder)

    def _model(self, obj: ObjectSpec) -> ContactModel:
        laws = [normal_law(obj, self.material, self.plate) for _ in self.jaws]
        return ContactModel(self.sim.engine, self.jaws, obj, laws, obj.position,
                            obj.object_mass(self.plate))

    def _widest_opening(self, cm: ContactModel):
        """The gap between the faces (at the contact points) with every actuator at the
        limit that opens it most [m]; None with more than one actuator."""
        if cm.na != 1:
            return None
        eng = self.sim.engine
        rest = float(sum(cm.gap0)) + cm.obj.size[0]
        q = eng.modal_input[:, 0] / eng.omega ** 2        # the static modes per newton
        per_newton = float((cm.Rx[0::2, :cm.m] @ q + cm.Ru[0::2, 0]).sum())
        lo, hi = eng.model.force_limits[0]
        return rest + max(per_newton * lo, per_newton * hi)

    def _start(self, obj, holder: bool) -> None:
        self.obj, self._holder_given = obj, holder
        self.cm = self._model(obj)
        self.placed = True
        self.x_obj = np.zeros(4)                          # s, r
        self.pull = np.zeros(2)
        self.anchors = np.zeros(self.cm.J)
        self.modes = tuple(PairMode() for _ in self.jaws)
        self.holder = holder and obj.holder is not None
        self.lam = np.zeros(2 * self.cm.J)
        self.impact = np.zeros(self.cm.J)
        self.touches = self.slips = self.events = 0
        self.crushed = False
        self.peak_pressure = 0.0
        self.peak_grip = 0.0
        self.friction_used = self.peak_friction = 0.0
        self.peak_compression = 0.0

    def remove(self) -> None:
        """Take the object away (its forces vanish with it)."""
        self.cm, self.placed = None, False

    def release(self) -> None:
        """The holder lets go: the object is held by the jaws alone (or falls free)."""
        self._require()
        self.holder = False

    def restart_peak_friction(self) -> None:
        """The friction share's peak from this instant on (it starts at the share now): a
        pull is judged on its own share, not on an impact's one-jaw bounces before it."""
        self._require()
        self.peak_friction = self.friction_used

    def set_pull(self, force) -> None:
        """An external force on the object [N] (x, y), held until changed."""
        self._require()
        f = np.asarray(force, dtype=float).reshape(-1)
        if f.size != 2 or not np.all(np.isfinite(f)):
            raise InputError([f"pull: must be two finite forces [fx, fy] in N, got "
                              f"{force!r}"])
        self.pull = f

    def _require(self) -> None:
        if self.cm is None:
            raise InputError(["object: no object is placed (place one first)"])

    # state --------------------------------------------------------------------------
    def _x_now(self, cm) -> np.ndarray:
        z = self.sim.z
        x = np.zeros(cm.n)
        x[:2 * cm.m] = z[:2 * cm.m]
        if self.cm is cm:
            x[2 * cm.m:] = self.x_obj
        return x

    def _u(self, cm, pull, anchors) -> np.ndarray:
        u = np.zeros(cm.nu)
        u[:cm.na] = self.sim.command
        u[cm.na:cm.na + 2] = pull
        u[cm.one] = 1.0
        u[cm.na + 3:] = anchors
        return u

    @property
    def loads(self) -> np.ndarray:
        """The jaws' generalised loads now (3 per jaw) [N, N m]."""
        if self.cm is None:
            return np.zeros(0)
        return self.cm.E @ self.lam

    # time ---------------------------------------------------------------------------
    def step(self, dt: float) -> None:
        if self.cm is None:
            self.sim.step(dt)
            return
        cm = self.cm
        x = self._x_now(cm)
        u = self._u(cm, self.pull, self.anchors)
        piece = cm.piece(self.modes, self.holder)
        if not self._fast_step(piece, x, u, dt):
            self._advance(x, u, dt)
        if any(md.normal != "apart" for md in self.modes):
            self._off_the_faces()

    def _off_the_faces(self) -> None:
        """An object pulled past a jaw face's end leaves that jaw (its contact opens; the
        slip is counted)."""
        cm = self.cm
        s = self.x_obj[:2]
        modes = list(self.modes)
        for k, md in enumerate(modes):
            lo, hi = cm.along[k]
            if md.normal != "apart" and not lo <= float(cm.dirs[2 * k + 1] @ s) <= hi:
                modes[k] = PairMode("apart")
                self.lam[2 * k:2 * k + 2] = 0.0
                self.slips += 1
        self.modes = tuple(modes)

    def _fast_step(self, piece, x, u, dt: float) -> bool:
        """The step in one product when the bound clears it of every event, and of any
        stress or normal force above the peaks so far (else False: the full search)."""
        fast = piece.fast(dt)
        if fast is None:
            return False
        PG, Ma, Bu, Bamp, L, nf, ns = fast
        xu = np.concatenate([x, u])
        amp = np.abs(Ma @ xu)
        v, w = Bu @ u, Bamp @ amp
        tol = 1.0 + PEAK_TOLERANCE
        if nf and not (v[:nf] > w[:nf]).all():
            return False
        if np.abs(v[nf:nf + ns]).max() + w[nf] > self.sim.peak_stress_ratio * tol:
            return False
        if (v[nf + ns:] + w[nf + 1:] > self.impact * tol).any():
            return False
        m2 = 2 * self.cm.m
        if all(md.normal == "apart" for md in self.modes):
            self.sim.step(dt)                 # the engine's own step: bit for bit
            self.x_obj = PG[m2:] @ xu         # ... and the object's alone
            return True
        x_new = PG @ xu
        self.sim.take(x_new[:m2], dt, 0.0)    # (the bound cleared the stress above)
        xu[:x_new.size] = x_new
        self.lam = L @ xu
        self._note_contact(self.lam, x_new, u)
        self.x_obj = x_new[m2:]
        return True

    @staticmethod
    def _functionals(piece, resp):
        """The piece's functionals along the response: (c0, c1, c2, W, lam)."""
        return (piece.C @ resp.P0 + piece.D @ resp.u, piece.C @ resp.P1,
                piece.C @ resp.P2, piece.C @ resp.W, resp.lam)

    def _advance(self, x, u, dt: float) -> None:
        """Through the pieces to the end of the step, its peak stress ratio noted."""
        cm = self.cm
        t, peak, count = 0.0, 0.0, 0
        n_inst = self.sim.engine.stress_instants(dt)
        while True:
            piece = cm.piece(self.modes, self.holder)
            resp = piece.response(x, u)
            hit = self._first_event(piece, resp, dt - t)
            end = dt - t if hit is None else hit[0]
            peak = max(peak, piece_peaks(piece, resp, end, n_inst, dt,
                                         self.sim.peak_stress_ratio, self.impact))
            x = resp.state(end)
            self.lam = piece.Lx @ x + piece.Lu @ u
            t += end
            if hit is None:
                break
            self.events += 1
            count += 1
            if count > MAX_EVENTS:
                self._chatter(t)
            u = self._switch(hit[1], x, u, piece)
        self.sim.take(x[:2 * cm.m], dt, peak)
        self.x_obj = x[2 * cm.m:].copy()
        piece = cm.piece(self.modes, self.holder)
        self.lam = piece.Lx @ x + piece.Lu @ u
        self._note_contact(self.lam, x, u)

    def _chatter(self, t: float):
        raise InputError([f"contact: {MAX_EVENTS} contact events in one step at "
                          f"t = {self.sim.time + t:.9f} s (chattering): give the object some "
                          f"damping"])

    def _first_event(self, piece, resp, T: float):
        """(instant, [event indices at it]) of the earliest event in (0, T], or None."""
        if not piece.kinds or T <= 0:
            return None
        c0, c1, c2, W, lam = self._functionals(piece, resp)
        start = 0.0
        at_zero = np.flatnonzero(c0 + (W.sum(axis=1)).real <= 0.0)
        if at_zero.size:
            # just switched here: which way do these go?
            probe = min(_PROBE, T)
            g = c0 + probe * (c1 + probe * c2) + (W @ np.exp(lam * probe)).real
            down = [int(i) for i in at_zero if g[i] <= 0.0]
            if down:
                return 0.0, down
            start = probe
        return earliest_zero(c0, c1, c2, W, lam, T, start)

    def _switch(self, events, x, u, piece):
        """The new modes after the events at state x; the stick anchors keep the
        tangential forces continuous. Returns the new u."""
        cm = self.cm
        lam = piece.Lx @ x + piece.Lu @ u
        modes = list(self.modes)
        mu = cm.obj.friction
        for i in events:
            kind, k = piece.kinds[i]
            md = modes[k]
            if kind in ("touch", "repress"):
                modes[k] = PairMode("pressed", md.bin if kind == "repress" else 0,
                                    "stick" if mu > 0 else "free", 0)
                self.touches += 1
                self.impact[k] = 0.0
            elif kind == "unload":
                rho = cm.Rx[2 * k] @ x + cm.Ru[2 * k] @ u + cm.Dl[2 * k] @ lam
                gap = cm.gap0[k] + rho
                modes[k] = PairMode("apart") if gap >= 0 else PairMode("overlap", md.bin)
            elif kind == "part":
                modes[k] = PairMode("apart")
            elif kind == "bin_up":
                modes[k] = PairMode("pressed", md.bin + 1, md.tangential, md.sign)
            elif kind == "bin_down":
                modes[k] = PairMode("pressed", md.bin - 1, md.tangential, md.sign)
            elif kind in ("slip_pos", "slip_neg"):
                modes[k] = PairMode("pressed", md.bin, "slip", 1 if kind == "slip_pos" else -1)
                self.slips += 1
            elif kind == "stop":
                modes[k] = PairMode("pressed", md.bin, "stick", 0)
        anchors = self._anchors_for(tuple(modes), x, u, lam)
        self.modes = tuple(modes)
        self.anchors = anchors
        return self._u(cm, self.pull, anchors)

    def _anchors_for(self, modes: tuple, x, u, lam) -> np.ndarray:
        """Stick anchors that keep each sticking jaw's tangential force what it was at the
        event (zero for a jaw that just touched), solved in the new piece: its forces
        depend on all anchors at once through the jaws' residual flexibility."""
        cm = self.cm
        anchors = self.anchors.copy()
        stick = [k for k, md in enumerate(modes)
                 if md.normal == "pressed" and md.tangential == "stick"]
        if not stick:
            return anchors
        piece = cm.piece(modes, self.holder)
        rows = [2 * k + 1 for k in stick]
        cols = [cm.anchor(k) for k in stick]
        target = np.array([lam[r] if self.modes[k].normal == "pressed" else 0.0
                           for k, r in zip(stick, rows)])
        u0 = u.copy()
        u0[cols] = 0.0
        base = piece.Lx[rows] @ x + piece.Lu[rows] @ u0
        anchors[stick] = np.linalg.solve(piece.Lu[np.ix_(rows, cols)], target - base)
        return anchors

    def _note_contact(self, lam, x, u) -> None:
        """The peaks, crush and slip that the contact forces now mean (in floats: this runs
        every step of a grip)."""
        cm, obj = self.cm, self.cm.obj
        lam_l = lam.tolist()
        N, T = lam_l[0::2], lam_l[1::2]
        n_max = max(N)
        if n_max <= 0.0:
            self.friction_used = 0.0
            return
        p = cm.laws[N.index(n_max)].pressure(n_max)
        if p == p:                                      # (nan: a flat, no pressure)
            self.peak_pressure = max(self.peak_pressure, p)
            if obj.crush_pressure is not None and p > obj.crush_pressure:
                self.crushed = True
        self.peak_grip = max(self.peak_grip, sum(N) / len(N))
        pen = (cm.pen_rows @ np.concatenate([x, u, lam])).tolist()
        comp = sum(max(0.0, -(g + q)) for g, q in zip(cm.gap0.tolist(), pen)) / obj.size[0]
        self.peak_compression = max(self.peak_compression, comp)
        if obj.crush_strain is not None and comp > obj.crush_strain:
            self.crushed = True
        used = friction_share(N, T, obj.friction)
        if used > 1.0 and self.friction_used <= 1.0:
            self.slips += 1                # past Coulomb's limit: it slips out
        self.friction_used = used
        self.peak_friction = max(self.peak_friction, used)

    # outputs ------------------------------------------------------------------------
    def penetrations(self) -> np.ndarray:
        return penetrations(self)

    def contact_state(self) -> ContactState | None:
        return contact_state(self)

    def output_vector(self) -> np.ndarray:
        """Every row of the engine's output matrix now, the contact loads' static part
        included."""
        y = self.sim.engine.output_matrix @ self.sim.z
        if self.cm is not None and self.lam.any():
            y = y + self.cm.Y_c @ self.loads
        return y

    def state(self) -> np.ndarray:
        """Physical displacements and velocities u, u' (ndof each)."""
        s = self.sim.state()
        if self.cm is not None and self.lam.any():
            R = self.cm.R_c
            s[:R.shape[0]] += R @ self.loads
        return s
