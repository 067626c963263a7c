"""A designed controller and the law that runs it sample by sample: the setpoint shaping
and feedforward, the feedback filter with integral action, the limits with conditional
integration (see :mod:`flexgripper.control.controller` for the design)."""

from __future__ import annotations

import json
from collections import deque
from dataclasses import dataclass, field
from operator import mul

import numpy as np

from ..errors import InputError

__all__ = ["ControllerDesign", "ControlLaw"]


@dataclass(frozen=True)
class ControllerDesign:
    """A discrete controller for one control period ``Ts`` (immutable, SI units)."""

    Ts: float
    plant: object                 # identified continuous control.TransferFunction [m/N]
    K_dc: float                   # its static gain [m/N]
    ff: np.ndarray                # F_u(z): FIR from the setpoint [m] to force [N]
    ref: np.ndarray               # F_y(z): FIR from the setpoint to the reference [m]
    ctrl_num: np.ndarray          # C(z) numerator in z^-1 [N/m]
    ctrl_den: np.ndarray          # C(z) denominator in z^-1, with the integrator (1 - z^-1)
    u_min: float
    u_max: float
    kind: str = "robust"          # "robust" | "pid"
    report: dict = field(default_factory=dict)
    delay: float = 0.0            # [s] the nominal plant's transport delay (shaping, report)

    @property
    def feedback_tf(self):
        """C(z) as a discrete control.TransferFunction (dt = Ts)."""
        from .plants import z_tf

        return z_tf(self.ctrl_num, self.ctrl_den, self.Ts)

    def new(self) -> "ControlLaw":
        return ControlLaw(self)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "control_period": self.Ts, "K_dc": self.K_dc,
                "ff": self.ff.tolist(), "ref": self.ref.tolist(),
                "ctrl_num": self.ctrl_num.tolist(), "ctrl_den": self.ctrl_den.tolist(),
                "u_min": self.u_min, "u_max": self.u_max,
                "report": json.loads(json.dumps(self.report, default=float)),
                **({"delay": self.delay} if self.delay else {})}


class ControlLaw:
    """The controller's state and one step per control period (anti-windup included)."""

    def __init__(self, design: ControllerDesign):
        self.d = design
        q, rem = np.polydiv(design.ctrl_den, [1.0, -1.0])
        if np.abs(rem).max() > 1e-9 * np.abs(design.ctrl_den).max():
            raise InputError(["controller: C(z) has no integrator (pole at z = 1)"])
        self.r_den = q / q[0]                      # R(z) = r_num / r_den
        self.r_num = design.ctrl_num / q[0]
        self.ff_sum = float(design.ff.sum())       # static force per metre of setpoint
        self.reset()

    def reset(self) -> None:
        d = self.d
        # plain floats and deques, newest first: a step is a dozen products, and numpy's
        # call overhead would be most of it at the control rate
        self._ff, self._ref = tuple(map(float, d.ff)), tuple(map(float, d.ref))
        self._num, self._den = tuple(map(float, self.r_num)), tuple(map(float, self.r_den[1:]))
        self._u_min, self._u_max = float(d.u_min), float(d.u_max)
        n = max(d.ff.size, d.ref.size)
        self.r_hist = deque([0.0] * n, maxlen=n)
        self.e_hist = deque([0.0] * self.r_num.size, maxlen=self.r_num.size)
        self.v_hist = deque([0.0] * (self.r_den.size - 1), maxlen=self.r_den.size - 1)
        self.w = 0.0                               # integrator output
        self.saturated = False
        self.u = 0.0
        self.y_ref = 0.0
        self._held_r = None                        # the setpoint held the last _held_n steps
        self._held_n = 0
        self._ff_now = 0.0

    def hold(self, r: float, u: float) -> None:
        """Continue from rest at setpoint r with force u (e.g. after a reset or a restart)."""
        for hist, value in ((self.r_hist, r), (self.e_hist, 0.0), (self.v_hist, 0.0)):
            hist.extend([float(value)] * hist.maxlen)
        self._held_n = 0                           # (the setpoint's sums afresh)
        self.w = u - self.ff_sum * r
        self.u = u

    def step(self, r: float, y: float) -> float:
        """Force command [N] for setpoint r [m] and measurement y [m] at this sample."""
        self.r_hist.appendleft(r)
        if r == self._held_r:
            self._held_n += 1
        else:
            self._held_r, self._held_n = r, 1
        # the setpoint's two sums change only while its history does: a setpoint held over
        # the whole history gives the last step's sums again (of equal numbers; a zero's
        # sign does not reach a sum of zeros)
        if self._held_n <= self.r_hist.maxlen:
            self._ff_now = sum(map(mul, self._ff, self.r_hist))
            self.y_ref = sum(map(mul, self._ref, self.r_hist))
        ff = self._ff_now
        e = self.y_ref - y
        self.e_hist.appendleft(e)
        v = sum(map(mul, self._num, self.e_hist))
        if self._den:
            v -= sum(map(mul, self._den, self.v_hist))
            self.v_hist.appendleft(v)
        w = self.w + v
        u = ff + w
        self.saturated = False
        # conditional integration: while the command is held at a limit the integrator does
        # not integrate further into it, so it holds what it had and recovery is immediate
        if u > self._u_max:
            u, self.saturated = self._u_max, True
            if v > 0:
                w = self.w
        elif u < self._u_min:
            u, self.saturated = self._u_min, True
            if v < 0:
                w = self.w
        self.w = w
        self.u = u
        return u
