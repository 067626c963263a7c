"""The gripper and an object as one piecewise-linear system: its pieces and their exact
closed-form response.

Coordinates: x = [q; v; s; r]: the engine's integrated modes and their rates, the object's
displacement from where it was placed and its velocity. Inputs: u = [f; pull; 1; xi_a]: the
actuator forces, an external force on the object, the constant 1 (gaps and laws' offsets),
and each jaw's stick anchor.

Each jaw j touches the object at the face point P_j opposite the object's centre (normal
n_j out of the jaw, tangent t_j). The contact forces on the object lambda = [N_j, T_j] act
on the jaws as -(N n + T t) at P_j, which the jaw's output point carries rigidly: three
generalised loads per jaw, whose static correction (the modes above the engine's cut-off)
enters in series with the contact law through their residual flexibility D, so a held grip
is exact. With u held, each contact state ("piece": every jaw open, pressed in a bin of its
law, sticking or slipping; the holder on or off) is linear, x' = A x + B u, and its response
is in closed form: x(t) = P0 + P1 t + P2 t^2 + Re(W e^(lambda t)) (the polynomial carries an
object that is free along a direction: released, or slipping).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["ContactModel", "Piece", "Response", "PairMode", "STATIC_MARGIN"]

#: static friction exceeds the kinetic coefficient by this fraction: a stick that starts
#: where a slip stopped (at the kinetic force) is inside the static cone, so the two do
#: not alternate at one instant
STATIC_MARGIN = 1e-3
#: how far past its edge a Hertz bin is left, as a fraction of its width
EDGE_BAND = 1e-6


@dataclass(frozen=True)
class PairMode:
    """One jaw's contact state: normal 'apart' | 'overlap' (open, after a damped parting
    left them overlapping; ``bin``: where it parted) | 'pressed' (in bin ``bin`` of its
    law); tangential 'free' |
    'stick' | 'slip' (friction sign ``sign`` on the object, along t)."""

    normal: str = "apart"
    bin: int = 0
    tangential: str = "free"
    sign: int = 0


class ContactModel:
    """Everything fixed about a device with an object placed: the jaws' maps, the object,
    the laws (one per jaw); pieces are built from it on demand and cached."""

    def __init__(self, engine, jaws, obj, laws, position, mass: float):
        m, na = engine.size, engine.modal_input.shape[1]
        model = engine.model
        self.engine, self.jaws, self.obj, self.laws = engine, tuple(jaws), obj, tuple(laws)
        self.m, self.na, self.J = m, na, len(jaws)
        self.n = 2 * m + 4
        self.nu = na + 3 + self.J
        self.mass = float(mass)
        self.position = np.asarray(position, float)
        G = np.hstack([model.outputs[j.output].T for j in jaws])          # (ndof, 3J)
        self.Bm_c, self.Y_c, R_c = engine.extra_inputs(G)
        self.R_c = R_c
        D = G.T @ R_c
        D = 0.5 * (D + D.T)
        Aq, Af = G.T @ engine.Phi, G.T @ engine.residual                  # (3J, m), (3J, na)
        J = self.J
        E = np.zeros((3 * J, 2 * J))
        Od = np.zeros((2 * J, 2))
        self.points, self.gap0, self.along = [], np.zeros(J), []
        for k, jaw in enumerate(jaws):
            P, where = jaw.foot(self.position)
            if not 0.0 <= where <= 1.0:
                raise InputError([f"object.position: {self.position.tolist()} m is not "
                                  f"opposite jaw {jaw.name!r}'s face (from {jaw.a.tolist()} "
                                  f"to {jaw.b.tolist()} m)"])
            o = np.asarray([o.point for o in model.spec.outputs if o.name == jaw.output][0])
            dx, dy = P - o
            T = np.array([[1.0, 0.0], [0.0, 1.0], [-dy, dx]])
            E[3 * k:3 * k + 3, 2 * k] = -T @ jaw.normal
            E[3 * k:3 * k + 3, 2 * k + 1] = -T @ jaw.tangent
            Od[2 * k], Od[2 * k + 1] = jaw.normal, jaw.tangent
            self.points.append(P)
            ends = sorted(float(jaw.tangent @ (e - P)) for e in (jaw.a, jaw.b))
            self.along.append(ends)              # the object's slide along t to each end
            self.gap0[k] = float(jaw.normal @ (self.position - P)) - obj.half_extent(jaw.normal)
        self.E, self.dirs = E, Od
        self.Dl = E.T @ D @ E
        n, nu = self.n, self.nu
        # rho0 = Rx x + Ru u: [n.(s - w); t.(s - w)] per jaw without the loads' own residual
        self.Rx = np.zeros((2 * J, n))
        self.Rx[:, :m] = E.T @ Aq
        self.Rx[:, 2 * m:2 * m + 2] = Od
        self.Ru = np.zeros((2 * J, nu))
        self.Ru[:, :na] = E.T @ Af
        #: rho_N of each jaw from [x; u; lambda] (the penetration is -(gap0 + rho_N))
        self.pen_rows = np.hstack([self.Rx, self.Ru, self.Dl])[0::2]
        self.Vx = np.zeros((2 * J, n))                   # rho' (the modal part's rate)
        self.Vx[:, m:2 * m] = E.T @ Aq
        self.Vx[:, 2 * m + 2:] = Od
        # x' = A0 x + B0 u + Bl lambda
        w = engine.omega
        A0 = np.zeros((n, n))
        i = np.arange(m)
        A0[i, m + i] = 1.0
        A0[m + i, i] = -w * w
        A0[m + i, m + i] = -2.0 * engine.zeta * w
        A0[2 * m, 2 * m + 2] = A0[2 * m + 1, 2 * m + 3] = 1.0
        B0 = np.zeros((n, nu))
        B0[m:2 * m, :na] = engine.modal_input
        B0[2 * m + 2:, na:na + 2] = np.eye(2) / self.mass
        self.A0, self.B0 = A0, B0
        self.Bl = np.zeros((n, 2 * J))
        self.Bl[m:2 * m] = self.Bm_c @ E
        self.Bl[2 * m + 2:] = Od.T / self.mass
        S = engine.stress_matrix
        self.S_z = S                                     # stress rows on [q; v; f]
        self.S_c = self.Y_c[self._stress_rows()] @ E     # ... per unit lambda
        self._pieces: dict = {}

    def _stress_rows(self) -> np.ndarray:
        eng = self.engine
        return eng.output_rows(*[("stress", h.name) for h in eng.model.hinges])

    @property
    def one(self) -> int:
        """Index of the constant 1 in u."""
        return self.na + 2

    def anchor(self, k: int) -> int:
        return self.na + 3 + k

    def piece(self, modes: tuple, holder: bool) -> "Piece":
        key = (modes, holder)
        p = self._pieces.get(key)
        if p is None:
            if len(self._pieces) > 4096:
                self._pieces.clear()
            p = self._pieces[key] = Piece(self, modes, holder)
        return p

    # the laws' coefficients in a mode -------------------------------------------------
    def normal_coeffs(self, k: int, mode: PairMode):
        """(stiffness, damping, constant): N = -k rho_N - c rho'_N + const in a bin (the
        damping is one constant: were it to follow the bins' stiffness, the force would jump
        at each grid point and a grip at one could chatter across it)."""
        law = self.laws[k]
        kb = float(law.slope[mode.bin])
        return kb, self.obj.damping, float(law.offset[mode.bin]) - kb * self.gap0[k]

    #: Coulomb's limit as events (stick -> slip -> stick) or, False, as a check: the jaws
    #: hold the object tangentially by a stick spring and the friction used is reported;
    #: past the limit the object slips out of the grip (a micro-object's kHz-MHz stick-slip
    #: would cost thousands of events per millisecond and tell the gripper nothing)
    slip_dynamics = False

    @property
    def tangential_damping(self) -> float:
        """A sticking contact's damper [N s/m]: the normal one's, times the stiffness
        ratio. (With slip as events it is none: a damper answers the object's acceleration
        at once and makes stick and slip alternate at one instant.)"""
        return 0.0 if self.slip_dynamics else self.obj.tangential_ratio * self.obj.damping

    def tangential_stiffness(self, k: int, mode: PairMode) -> float:
        return self.obj.tangential_ratio * float(self.laws[k].slope[mode.bin])


@dataclass
class Response:
    """The closed form of one piece from a start state, u held: x(t) = P0 + P1 t + P2 t^2
    + Re(W e^(lam t)); ``amp`` = |a| of the decaying part."""

    P0: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    W: np.ndarray                # (n, k) complex
    lam: np.ndarray              # (k,) complex
    a: np.ndarray                # (k,) complex modal amplitudes
    u: np.ndarray

    def state(self, t: float) -> np.ndarray:
        return self.P0 + t * (self.P1 + t * self.P2) + (self.W @ np.exp(self.lam * t)).real

    def states(self, ts: np.ndarray) -> np.ndarray:
        """(n, len(ts)): the state at each instant."""
        ts = np.asarray(ts, float)
        return (self.P0[:, None] + np.outer(self.P1, ts) + np.outer(self.P2, ts * ts)
                + (self.W @ np.exp(np.outer(self.lam, ts))).real)


class Piece:
    """One contact state: lambda = Lx x + Lu u, x' = A x + B u, its eigen-decomposition
    (over the coordinates that have stiffness), and the functionals that must stay > 0 in
    it (rows C x + D u, one per event)."""

    def __init__(self, cm: ContactModel, modes: tuple, holder: bool):
        self.cm, self.modes, self.holder = cm, modes, holder
        self._forces()
        A = cm.A0 + cm.Bl @ self.Lx
        B = cm.B0 + cm.Bl @ self.Lu
        if holder and cm.obj.holder is not None:
            kh, zh = cm.obj.holder
            m2 = 2 * cm.m
            A[m2 + 2:, m2:m2 + 2] -= np.eye(2) * kh / cm.mass
            A[m2 + 2:, m2 + 2:] -= np.eye(2) * 2.0 * zh * np.sqrt(kh / cm.mass)
        self.A, self.B = A, B
        self._split()
        self._events()
        self.S_x = np.hstack([cm.S_z[:, :2 * cm.m], np.zeros((cm.S_z.shape[0], 4))]) \
            + cm.S_c @ self.Lx
        self.S_u = cm.S_c @ self.Lu
        self.S_u[:, :cm.na] += cm.S_z[:, 2 * cm.m:]
        self.stress_weight = np.abs(self.S_x[:, self.cidx] @ self.V).max(axis=0)
        self._steps: dict = {}
        self._exact: dict = {}

    # contact forces ------------------------------------------------------------------
    def _forces(self) -> None:
        cm = self.cm
        nl = 2 * cm.J
        M = np.eye(nl)
        Hx = np.zeros((nl, cm.n))
        Hu = np.zeros((nl, cm.nu))
        for k, mode in enumerate(self.modes):
            iN, iT = 2 * k, 2 * k + 1
            if mode.normal != "pressed":
                continue
            kb, cb, const = cm.normal_coeffs(k, mode)
            M[iN] += kb * cm.Dl[iN]
            Hx[iN] = -kb * cm.Rx[iN] - cb * cm.Vx[iN]
            Hu[iN] = -kb * cm.Ru[iN]
            Hu[iN, cm.one] += const
            if mode.tangential == "stick":
                kt = cm.tangential_stiffness(k, mode)
                M[iT] += kt * cm.Dl[iT]
                Hx[iT] = -kt * cm.Rx[iT] - cm.tangential_damping * cm.Vx[iT]
                Hu[iT] = -kt * cm.Ru[iT]
                Hu[iT, cm.anchor(k)] += kt
            elif mode.tangential == "slip":
                M[iT, iN] -= mode.sign * cm.obj.friction
        Mi = np.linalg.inv(M)
        self.Lx, self.Lu = Mi @ Hx, Mi @ Hu

    # free directions and the eigen-decomposition --------------------------------------
    def _split(self) -> None:
        """Coordinates with stiffness (c) and the object's free ones (f): nothing depends
        on the free ones, so their response is integrated from the others'."""
        cm = self.cm
        m2 = 2 * cm.m
        dirs = []
        if not (self.holder and cm.obj.holder is not None):
            for k, mode in enumerate(self.modes):
                if mode.normal == "pressed":
                    dirs.append(cm.dirs[2 * k])
                    if mode.tangential == "stick":
                        dirs.append(cm.dirs[2 * k + 1])
            if dirs:
                _, sv, Vt = np.linalg.svd(np.array(dirs))
                rank = int((sv > 1e-9).sum())
                Q = Vt.T                         # columns: constrained, then free
            else:
                rank, Q = 0, np.eye(2)
        else:
            rank, Q = 2, np.eye(2)
        self.Q = Q
        T = np.eye(cm.n)
        T[m2:m2 + 2, m2:m2 + 2] = Q
        T[m2 + 2:, m2 + 2:] = Q
        self.T = T                               # x = T x'
        A = T.T @ self.A @ T
        B = T.T @ self.B
        free = [m2 + i for i in range(rank, 2)]
        fvel = [m2 + 2 + i for i in range(rank, 2)]
        fidx = free + fvel
        cidx = [i for i in range(cm.n) if i not in fidx]
        if fidx and np.abs(A[np.ix_(cidx, fidx)]).max(initial=0.0) > 1e-9 * np.abs(A).max():
            raise AssertionError("free object coordinates feed back")   # by construction
        self.cidx, self.free, self.fvel = cidx, free, fvel
        Acc = A[np.ix_(cidx, cidx)]
        lam, V = np.linalg.eig(Acc)
        cond = np.linalg.cond(V)
        if not np.isfinite(cond) or cond > 1e12:
            raise InputError([f"contact: the contact state {self.modes} has a critically "
                              f"damped mode (eigenvectors' condition {cond:.3g}); change "
                              f"the object's damping_time slightly"])
        self.lam, self.V, self.Vinv = lam, V, np.linalg.inv(V)
        self.Acc_inv_B = np.linalg.solve(Acc, B[cidx])           # x_css = -this @ u
        self.Af = A[np.ix_(fvel, cidx)]                            # free accelerations
        self.Bf = B[fvel]

    def response(self, x0: np.ndarray, u: np.ndarray) -> Response:
        """The closed form from state x0 (original coordinates) with u held."""
        cm, T = self.cm, self.T
        xp = T.T @ x0
        cidx = self.cidx
        xss = -self.Acc_inv_B @ u
        a = self.Vinv @ (xp[cidx] - xss)
        n, k = cm.n, self.lam.size
        P0, P1, P2 = np.zeros(n), np.zeros(n), np.zeros(n)
        W = np.zeros((n, k), complex)
        P0[cidx] = xss
        W[cidx] = self.V * a
        if self.free:
            alpha0 = self.Af @ xss + self.Bf @ u
            beta = (self.Af @ self.V) * a                          # (nf, k)
            lam = self.lam
            il = np.where(lam != 0, 1.0 / np.where(lam != 0, lam, 1.0), 0.0)
            for j, (ip, iv) in enumerate(zip(self.free, self.fvel)):
                s0, r0 = xp[ip], xp[iv]
                b = beta[j]
                P0[iv] = r0 - (b * il).sum().real
                P1[iv] = alpha0[j]
                W[iv] = b * il
                P0[ip] = s0 - (b * il * il).sum().real
                P1[ip] = r0 - (b * il).sum().real
                P2[ip] = 0.5 * alpha0[j]
                W[ip] = b * il * il
        # back to the original coordinates
        return Response(T @ P0, T @ P1, T @ P2, T @ W, self.lam, a, u)

    # events ------------------------------------------------------------------------
    def _events(self) -> None:
        """Rows (C, D) of what must stay > 0 in this piece, with what each one's zero
        means: (kind, jaw)."""
        cm = self.cm
        rows, kinds = [], []
        Lx, Lu = self.Lx, self.Lu

        def lam_row(i):                 # lambda_i = Lx[i] x + Lu[i] u
            return Lx[i], Lu[i]

        def rho_row(i):                 # rho_i with the loads' residual
            return cm.Rx[i] + cm.Dl[i] @ Lx, cm.Ru[i] + cm.Dl[i] @ Lu

        for k, mode in enumerate(self.modes):
            iN, iT = 2 * k, 2 * k + 1
            gc, gd = rho_row(iN)
            gd = gd.copy()
            gd[cm.one] += cm.gap0[k]                 # gap = gap0 + rho_N
            law = cm.laws[k]
            if mode.normal == "apart":
                rows.append((gc, gd))
                kinds.append(("touch", k))
            elif mode.normal == "overlap":
                rows.append((-gc, -gd))
                kinds.append(("part", k))
                # -(N the law would give in the bin it parted in)
                kb = float(law.slope[mode.bin])
                d = kb * gd
                d[cm.one] -= float(law.offset[mode.bin])
                rows.append((kb * gc + cm.obj.damping * cm.Vx[iN], d))
                kinds.append(("repress", k))
            else:
                C, D = lam_row(iN)
                rows.append((C, D))
                kinds.append(("unload", k))
                b = mode.bin
                # a bin is left EDGE_BAND of its width beyond its edge: a state resting on
                # an edge (where round-off puts it just across in either bin) stays put
                if b > 0:                              # delta - edges[b] > 0
                    d = -gd.copy()
                    d[cm.one] -= law.edges[b] - EDGE_BAND * (law.edges[b] - law.edges[b - 1])
                    rows.append((-gc, d))
                    kinds.append(("bin_down", k))
                if b + 1 < law.edges.size:             # edges[b+1] - delta > 0
                    d = gd.copy()
                    width = law.edges[b + 1] - law.edges[b]
                    d[cm.one] += law.edges[b + 1] + EDGE_BAND * width
                    rows.append((gc, d))
                    kinds.append(("bin_up", k))
                mu = cm.obj.friction * (1.0 + STATIC_MARGIN)   # static, for sticking
                if mode.tangential == "stick" and cm.slip_dynamics:
                    TC, TD = lam_row(iT)
                    rows.append((mu * C - TC, mu * D - TD))
                    kinds.append(("slip_pos", k))
                    rows.append((mu * C + TC, mu * D + TD))
                    kinds.append(("slip_neg", k))
                elif mode.tangential == "slip":
                    rows.append((-mode.sign * cm.Vx[iT], np.zeros(cm.nu)))
                    kinds.append(("stop", k))
        self.kinds = kinds
        if rows:
            self.C = np.array([r[0] for r in rows])
            self.D = np.array([r[1] for r in rows])
        else:
            self.C, self.D = np.zeros((0, cm.n)), np.zeros((0, cm.nu))
        self.weight = np.abs(self.C[:, self.cidx] @ self.V) if rows else np.zeros((0, 0))

    def fast(self, dt: float):
        """The regular step of this piece without an event, for steps of dt [s]: one
        product [x; u] -> x(dt), and the certificate that no event (and no stress or
        force above the levels given) can happen in it, from the modal amplitudes
        a = Ma [x; u]: each functional's static value Gu u less Wabs |a|. None for a piece
        with a free object coordinate (its response is polynomial)."""
        st = self._steps.get(dt)
        if st is None:
            if self.free:
                return None
            Phi, Gam = self.stepper(dt)
            Tt = self.T.T
            Ma = np.hstack([self.Vinv @ Tt, self.Vinv @ self.Acc_inv_B])     # a = Ma [x; u]
            PT = self.T                                                      # x_ss = -PT AiB u
            xss_u = -PT @ self.Acc_inv_B                                     # (n, nu)
            grow = np.exp(np.maximum(self.lam.real, 0.0) * dt)
            Gu = self.C @ xss_u + self.D
            Wabs = np.abs(self.C @ PT @ self.V) * grow
            Su = self.S_x @ xss_u + self.S_u
            Sabs = self.stress_weight * grow
            Nrows = self.Lx[0::2] @ xss_u + self.Lu[0::2]
            Nabs = np.abs(self.Lx[0::2] @ PT @ self.V) * grow
            # one product each: the values at rest under u (events, stress rows, normal
            # forces) and the amplitudes' share of their bounds
            Bu = np.vstack([Gu, Su, Nrows])
            Bamp = np.vstack([Wabs, Sabs[None, :], Nabs])
            L = np.hstack([self.Lx, self.Lu])
            st = (np.hstack([Phi, Gam]), Ma, Bu, Bamp, L, len(self.kinds), Su.shape[0])
            if len(self._steps) > 8:
                self._steps.clear()
            self._steps[dt] = st
        return st

    def stepper(self, dt: float):
        """(Phi, Gamma): x(dt) = Phi x + Gamma u, real, for the cached regular step."""
        st = self._exact.get(dt)
        if st is None:
            n = self.cm.n
            Phi = np.column_stack([self.response(e, np.zeros(self.cm.nu)).state(dt)
                                   for e in np.eye(n)])
            Gam = np.column_stack([self.response(np.zeros(n), e).state(dt)
                                   for e in np.eye(self.cm.nu)])
            if len(self._exact) > 8:
                self._exact.clear()
            st = self._exact[dt] = (Phi, Gam)
        return st
