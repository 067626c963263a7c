"""Grip-force control in the controller node: approach, contact, force, release.

A goal (control_msgs/action/GripperCommand's: ``position`` = the gap between the jaws' faces
[m], ``max_effort`` = the grip force [N]) closes or opens the jaws:

- approach: position control (the node's designed law) toward the gap, the setpoint moving
  at ``approach_speed`` of gap;
- contact is detected from the measurement alone, with no force sensor: the jaws' statics
  give point C as y = K f + C_cc N, with K the identified static gain and C_cc point C's
  motion per newton of grip force on each jaw (the mechanism's compliance at the faces'
  mid-height, a direct solve). In free air a model of the identified transfer function,
  driven by the commands, predicts y; the residual over C_cc estimates N;
- force control (bumpless: it starts from the command in force, at half the goal's force):
  an integral law on the static estimate N = (y - K f) / C_cc (its mean over the lever
  mode's aliased period on a soft object), whose gain follows the grip's stiffness: the
  object's compliance C_o = -dy/dN, fitted while it was being pressed in the approach. The
  force reference rises from the contact's force to the goal's along a raised cosine over
  ``force_rise_time`` or three of the loop's time constants, whichever is longer;
- the goal ends like ros2_controllers' gripper action: reached (``reached_goal``) when the
  gap is within 1 um of the goal; stalled on the object (``stalled``, not reached) once
  the grip force has settled within 2 % of max_effort for 5 ms; aborted, saying why, when
  the actuator sits at its limit for STUCK_TIME short of the goal (a close that meets
  nothing, or a grip force beyond what the jaws give). The grip is then held until the
  next goal; a goal that opens the jaws lets go under force control first (the force down
  to zero), then opens in position control.

The estimate is exact at rest (the statics are the model's); while the jaws move it lags by
the free-air prediction's error. ``flexgripper run --scenario grasp`` prints how far it is
from the device's true force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import mul

import numpy as np

__all__ = ["GraspLogic", "GraspGoal", "jaw_statics"]

#: settled: within this fraction of the grip force, for SETTLE_TIME
SETTLE_BAND, SETTLE_TIME = 0.02, 0.005
#: contact: the estimate passes this fraction of the goal's grip force; the object's
#: compliance is fitted from LEARN_FROM on (below, the free-air prediction's own error,
#: a few uN while the jaws move, would dominate a soft object's first micronewtons)
LEARN_FROM, CONTACT_AT = 0.25, 0.5
#: the force loop's share of the error corrected per period, stiff and soft objects
STIFF_SHARE, SOFT_SHARE = 0.3, 0.03
#: a goal ends, aborted, after the actuator has been at its limit this long short of it [s]
STUCK_TIME = 0.02
#: the goal gap is reached within this [m]
GAP_TOLERANCE = 1e-6


@dataclass(frozen=True)
class JawStatics:
    """What the controller knows of the jaws (a static solve of the mechanism)."""

    K: float                     # point C per newton of actuator force [m/N]
    C_cc: float                  # point C per newton of grip force on each jaw [m/N]
    gap_rest: float              # gap between the faces at their mid-height, at rest [m]
    gap_per_c: float             # d gap / d point C under the actuator [-]


def jaw_statics(model) -> JawStatics:
    """The jaws' statics from the assembled model (two jaws facing each other)."""
    spec = model.spec
    jaws = spec.jaws
    if len(jaws) != 2:
        raise ValueError("grip-force control needs two jaws facing each other")
    K = model.K
    c_row = model.controlled
    mids = [0.5 * (j.a + j.b) for j in jaws]
    Gs = []
    for j, P in zip(jaws, mids):
        o = next(o.point for o in spec.outputs if o.name == j.output)
        dx, dy = P - o
        T = np.array([[1.0, 0.0], [0.0, 1.0], [-dy, dx]])
        Gs.append(model.outputs[j.output].T @ T)          # (ndof, 2): force at P
    grip = sum(G @ (-j.normal) for G, j in zip(Gs, jaws))  # the object pushes them apart
    u_grip = np.linalg.solve(K, grip)
    u_act = np.linalg.solve(K, model.input_matrix[:, 0])
    gap_rest = float(np.dot(mids[1] - mids[0], jaws[0].normal))
    opening = -sum(float(j.normal @ (G.T @ u_act)) for G, j in zip(Gs, jaws))
    return JawStatics(float(c_row @ u_act), float(c_row @ u_grip), gap_rest,
                      opening / float(c_row @ u_act))


@dataclass
class GraspGoal:
    position: float              # gap [m]
    effort: float                # grip force [N]
    done: bool = False
    reached_goal: bool = False
    stalled: bool = False
    message: str = ""


def _model_step(A: list, B: list, C: list, D: float):
    """``step(x, u) -> (x', y')``: the free-air model's state after a period of u, and its
    output there, in floats. Of order two (the gripper's) written out: a sum of two
    products is sum()'s to the bit on every Python (3.12's compensated sum rounds two
    terms as one addition), at a fifth of the comprehension's cost; of any other order, the
    comprehension of sum()s."""
    if len(A) == 2:
        (a00, a01), (a10, a11), (b0, b1), (c0, c1) = A[0], A[1], B, C

        def step(x, u):
            x0, x1 = x
            n0 = 0.0 + a00 * x0 + a01 * x1 + b0 * u
            n1 = 0.0 + a10 * x0 + a11 * x1 + b1 * u
            return [n0, n1], 0.0 + c0 * n0 + c1 * n1 + D * u
        return step

    def general(x, u):
        x = [sum(map(mul, row, x)) + b * u for row, b in zip(A, B)]
        return x, sum(map(mul, C, x)) + D * u
    return general


class GraspLogic:
    """The grasp state machine of a :class:`~flexgripper.nodes.controller.ControllerNode`."""

    def __init__(self, node, plant, params: dict):
        import control

        self.node, self.params = node, params
        self.jaws = jaw_statics(node.model)
        self.Ts = 1.0 / params["control_rate"]
        d = control.c2d(control.ss(plant), self.Ts)
        self.A, self.B = np.asarray(d.A), np.asarray(d.B)[:, 0]
        self.C, self.D = np.asarray(d.C)[0], float(np.asarray(d.D)[0, 0])
        # the model's static gain is the mechanism's own (the identified one is 6e-4 off:
        # a few uN of phantom grip force at the cell's scale)
        dc = float(self.C @ np.linalg.solve(np.eye(self.A.shape[0]) - self.A, self.B) + self.D)
        self.C, self.D = self.C * self.jaws.K / dc, self.D * self.jaws.K / dc
        self.xp = None
        self._model = None            # the free-air model's step (_model_step), made once
        self.phase = "idle"           # idle | approach | force | release | open
        self.goal: GraspGoal | None = None
        self.estimate = 0.0           # grip force per jaw [N]
        self.f_ref = 0.0
        self._reset_fit()
        self._settled, self._limit_time, self._stuck = 0, 0.0, 0.0
        self.u = 0.0

    def _reset_fit(self):
        self._fit = np.zeros(5)       # sums of 1, N, y, N^2, N y (compliance fit)
        self.C_o = 0.0

    # goals ---------------------------------------------------------------------------
    def gap(self, y: float) -> float:
        return self.jaws.gap_rest + self.jaws.gap_per_c * y

    def c_of_gap(self, gap: float) -> float:
        return (gap - self.jaws.gap_rest) / self.jaws.gap_per_c

    def refusal(self, position: float, effort: float) -> str | None:
        if not (math.isfinite(position) and math.isfinite(effort)):
            return f"position {position!r} m and max_effort {effort!r} N must be finite"
        r = self.c_of_gap(position)
        closing = self.node.y is not None and position < self.gap(self.node.y)
        if closing and not effort > 0:
            return (f"max_effort: give the grip force [N] (> 0) to close on an object, got "
                    f"{effort:g}")
        why = None if closing else self.node.refusal(r)
        if why is not None:
            return f"position {position * 1e3:.4g} mm: {why}"
        return None

    def start(self, position: float, effort: float) -> GraspGoal:
        """A new goal; the one before it ends (neither reached nor stalled) unless the new
        one is refused."""
        goal = GraspGoal(float(position), float(effort))
        why = self.refusal(goal.position, goal.effort)
        if why is not None:
            goal.done, goal.message = True, f"refused: {why}"
            return goal
        if self.goal is not None and not self.goal.done:
            self.goal.done, self.goal.message = True, "preempted by a new goal"
        self.goal = goal
        y = self.node.y if self.node.y is not None else 0.0
        self._settled, self._limit_time, self._stuck = 0, 0.0, 0.0
        if position >= self.gap(y):
            if self.phase in ("force", "release"):
                # let go under force control first: the force falls to zero, then the
                # position law takes over with the jaws free (no bump, no wound integral)
                self.phase, self.t_force = "release", 0.0
                self.f_start = max(self.estimate, 0.0)
            else:
                self._open()
        else:
            if self.phase in ("force", "release"):
                self.node.law.hold(y, self.node.last_u)
            self.phase = "approach"
            self.r = y
            self._reset_fit()
        return goal

    def _open(self) -> None:
        self.phase = "open"
        self.node.setpoint = self.c_of_gap(self.goal.position)

    # the control step --------------------------------------------------------------
    def predict(self, u_applied: float) -> float:
        """The free-air model's point C at this sample: its state advanced over the last
        period by the command held over it (from rest under that command at first)."""
        if self._model is None:            # plain floats: a step is a handful of products
            self._model = _model_step(self.A.tolist(), self.B.tolist(), self.C.tolist(),
                                      self.D)
        if self.xp is None:
            n = self.A.shape[0]
            self.xp = (np.linalg.solve(np.eye(n) - self.A, self.B) * u_applied).tolist()
            return sum(map(mul, self.C.tolist(), self.xp)) + self.D * u_applied
        self.xp, y = self._model(self.xp, u_applied)
        return y

    def step(self, y: float) -> float | None:
        """The command for this sample while a grasp phase runs; None: the node's law."""
        u_prev = self.node.last_u
        y_free = self.predict(u_prev)
        if self.phase == "release":
            return self._release_step(y, u_prev)
        if self.phase == "force":
            return self._force_step(y, u_prev)
        self.estimate = (y - y_free) / self.jaws.C_cc     # the free-air model's residual
        if self.phase == "approach":
            return self._approach_step(y, u_prev)
        if self.phase == "open" and self.goal and not self.goal.done and \
                abs(self.gap(y) - self.goal.position) < GAP_TOLERANCE:
            self._count_settled(True)
        return None

    def _approach_step(self, y: float, u_prev: float) -> float | None:
        """Close at approach_speed in position control (None: the node's law) until the
        estimate says contact; then the force loop's first step."""
        N, goal = self.estimate, self.goal
        if N > LEARN_FROM * goal.effort:
            self._learn(N, y)           # the contact's compliance, as it is pressed
        if N > CONTACT_AT * goal.effort:
            self._begin_force(y, u_prev)
            return self._force_step(y, u_prev)
        target = self.c_of_gap(goal.position)
        step = self.params["approach_speed"] * self.Ts / abs(self.jaws.gap_per_c)
        self.r = max(target, self.r - step)
        self.node.setpoint = self.r
        if abs(self.gap(y) - goal.position) < GAP_TOLERANCE:
            self._count_settled(True, reached=True)
        elif self.r == target and self.node.law.saturated:
            self._stuck += self.Ts
            if self._stuck > STUCK_TIME and not goal.done:
                goal.done = True
                where = (f"aborted: the jaws stopped at a gap of {self.gap(y) * 1e3:.4g} mm "
                         f"with the actuator at its limit")
                goal.message = (
                    f"{where}, gripping with {N * 1e3:.4g} mN, the most it gives: "
                    f"{goal.effort * 1e3:.4g} mN is beyond this gripper on this object"
                    if N > LEARN_FROM * CONTACT_AT * goal.effort else
                    f"{where}, short of {goal.position * 1e3:.4g} mm and touching nothing")
                self.phase = "idle"
        return None

    def _release_step(self, y: float, u_prev: float) -> float | None:
        """The grip force down to zero along the raised cosine, then the position law."""
        N = self._estimate(y, u_prev)
        s, share = self._ramp()
        self.f_ref = self.f_start * 0.5 * (1 + math.cos(math.pi * s))
        if s >= 1.0 and (N <= SETTLE_BAND * max(self.f_start, 1e-300)
                         or self.t_force > self.rise + STUCK_TIME):
            self.node.law.hold(y, u_prev)        # free of the object: the statics agree
            self._open()
            return None
        return self._integrate(N, share)

    def _begin_force(self, y: float, u: float) -> None:
        from collections import deque

        n = max(1, round(1.0 / (self._aliased_hz() * self.Ts)))
        self._recent = deque([max(0.0, (y - self.jaws.K * u) / self.jaws.C_cc)] * n, maxlen=n)
        self.phase = "force"
        self.t_force = 0.0
        self.f_start = max(0.0, (y - self.jaws.K * u) / self.jaws.C_cc)
        self.u = u

    def _estimate(self, y: float, u_prev: float) -> float:
        """The grip force per jaw in contact. The statics hold there, stiff or soft (the
        free-air prediction does not: the object moves the lever's mode); on a soft object
        the jaws ring at that mode (aliased to 112 Hz at 1 kHz), which a mean over its
        aliased period removes."""
        j = self.jaws
        w = self.C_o / (self.C_o + j.C_cc)
        N_static = (y - j.K * u_prev) / j.C_cc
        self._recent.append(N_static)
        self.estimate = (1.0 - w) * N_static + w * sum(self._recent) / len(self._recent)
        return self.estimate

    def _ramp(self) -> tuple[float, float]:
        """(where along the reference's raised cosine, the loop's share of the error per
        period). A stiff grip is quasi-static; on a soft one the jaws ring at the lever's
        mode (1 % damped), which a faster integral would excite; the reference rises over
        at least three of the loop's time constants."""
        w = self.C_o / (self.C_o + self.jaws.C_cc)
        share = STIFF_SHARE * (1.0 - w) + SOFT_SHARE * w
        rise = max(self.params["force_rise_time"], 3.0 * self.Ts / share)
        self.t_force += self.Ts
        self.rise = rise
        return min(1.0, self.t_force / rise), share

    def _integrate(self, N: float, share: float) -> float:
        j = self.jaws
        gain = share * (j.C_cc + self.C_o) / j.K  # newtons of command per newton of error
        lo, hi = self.node.u_limits
        self.u = min(hi, max(lo, self.u + gain * (N - self.f_ref)))
        return self.u

    def _force_step(self, y: float, u_prev: float) -> float:
        N = self._estimate(y, u_prev)
        goal = self.goal
        s, share = self._ramp()
        self.f_ref = self.f_start + (goal.effort - self.f_start) * 0.5 * (1 - math.cos(math.pi * s))
        self._integrate(N, share)
        lo, hi = self.node.u_limits
        if not goal.done:
            ok = s >= 1.0 and abs(N - goal.effort) <= SETTLE_BAND * goal.effort
            self._count_settled(ok, stalled=True)
            if self.u in (lo, hi) and s >= 1.0 and N < (1 - SETTLE_BAND) * goal.effort:
                self._limit_time += self.Ts
                if self._limit_time > STUCK_TIME:
                    goal.done = True
                    goal.message = (f"aborted: the grip force stays at {N * 1e3:.4g} mN with "
                                    f"the actuator at its limit ({self.u:g} N); "
                                    f"{goal.effort * 1e3:.4g} mN is beyond this gripper on "
                                    f"this object")
            else:
                self._limit_time = 0.0
        return self.u

    def _aliased_hz(self) -> float:
        """The lightest-damped mode of the identified model as the samples see it [Hz]."""
        lam = np.linalg.eigvals(self.A).astype(complex)
        f = np.abs(np.angle(lam)) / (2 * np.pi * self.Ts)
        return float(max(f.max(), 1.0))

    def _learn(self, N: float, y: float) -> None:
        """Fit y = y0 - C_o N while the contact is pressed in the approach."""
        f = self._fit + np.array([1.0, N, y, N * N, N * y])
        self._fit = f
        n, sN, sy, sNN, sNy = f
        var = sNN - sN * sN / n
        if n > 3 and var > 1e-6 * max(sNN, 1e-300):
            self.C_o = max(0.0, -(sNy - sN * sy / n) / var)

    def _count_settled(self, ok: bool, stalled: bool = False, reached: bool = False) -> None:
        self._settled = self._settled + 1 if ok else 0
        if self._settled * self.Ts >= SETTLE_TIME or reached:
            g = self.goal
            g.done = True
            g.stalled = stalled
            g.reached_goal = not stalled
            g.message = "holding the object" if stalled else "reached the gap"
            if self.phase != "force":
                self.phase = "idle"

    def feedback(self, y: float | None) -> dict:
        """GripperCommand's feedback/result fields now."""
        g = self.goal
        return {"position": self.gap(y) if y is not None else math.nan,
                "effort": self.estimate, "stalled": bool(g and g.stalled),
                "reached_goal": bool(g and g.reached_goal)}
