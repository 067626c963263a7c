"""A steady-state Kalman filter of the controlled output, from the identified model.

The model is the identified transfer function discretised with the control period (exact
zero-order hold, :func:`flexgripper.control.plants.discretize`'s model as a state space),
with one more state: a force disturbance d that walks at random (``disturbance``, its
intensity [N/sqrt(s)]) and adds to the command. It is what keeps the estimate unbiased when
the device's static gain differs from the model's: the filter finds the force that explains
the difference, as an integrator would::

    x_{k+1} = A x_k + B (u_k + d_k),    d_{k+1} = d_k + w_k,   var(w) = disturbance^2 Ts
    y_k     = C x_k + v_k,              var(v) = R  (the sensor's noise and ADC, per sample)

The filter runs in its current form: at sample k the prior x^-_k (from the last estimate and
the force that acted since), then the estimate x^+_k = x^-_k + K (y_k - C x^-_k), whose output
C x^+_k the control law takes instead of y_k. With the model equal to the plant the estimate's
error evolves on its own, so the designed step response is unchanged; only the noise that
reaches the loop is filtered.

The gain comes from the prior covariance P of the discrete algebraic Riccati equation
(scipy's solve_discrete_are); :attr:`KalmanEstimator.predicted_variance` is the filter's own
prediction of var(C x^+ - y_true) under its assumptions, and :meth:`error_variance` the
variance for any other noise and disturbance levels (a Lyapunov equation of the error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["KalmanEstimator", "design_estimator"]


@dataclass(frozen=True)
class KalmanEstimator:
    """An immutable filter design; :meth:`new` gives its running state."""

    Ts: float
    # the model in scaled units: the output in units of the noise (y / sqrt(R)), the
    # disturbance state in units of its step's RMS (step_d [N])
    A: np.ndarray                  # augmented: [x; d]
    B: np.ndarray                  # input matrix of the command u [per N]
    C: np.ndarray
    K: np.ndarray                  # steady-state gain of the current form
    R: float                       # measurement variance per sample [m^2]
    Q: np.ndarray                  # process covariance per step
    P: np.ndarray                  # prior covariance (Riccati)
    step_d: float                  # [N]

    @property
    def predicted_variance(self) -> float:
        """var(C x^+ - y) predicted by the filter: C (I - K C) P C^T [m^2]."""
        Pp = (np.eye(self.P.shape[0]) - np.outer(self.K, self.C)) @ self.P
        return float(self.C @ Pp @ self.C) * self.R

    @property
    def reduction(self) -> float:
        """The measurement's variance over the estimate's error variance (predicted)."""
        return self.R / self.predicted_variance

    def error_variance(self, R: float, disturbance: float = 0.0) -> float:
        """var(C x^+ - y) of this filter when the noise has variance R and the force
        disturbance intensity ``disturbance`` [N/sqrt(s)] (a Lyapunov equation)."""
        from scipy.linalg import solve_discrete_lyapunov

        n = self.A.shape[0]
        M = np.eye(n) - np.outer(self.K, self.C)         # x^+ error: M (A e + w) - K v
        F = M @ self.A
        Q = np.zeros((n, n))
        Q[-1, -1] = (disturbance / self.step_d) ** 2 * self.Ts
        S = solve_discrete_lyapunov(F, M @ Q @ M.T + R / self.R * np.outer(self.K, self.K))
        return float(self.C @ S @ self.C) * self.R

    def new(self) -> "RunningEstimate":
        return RunningEstimate(self)


class RunningEstimate:
    """The filter's state: :meth:`update` once per sample, with the force that acted.

    Plain floats: three states at the control rate cost a microsecond this way, several
    through numpy's per-call overhead."""

    def __init__(self, design: KalmanEstimator):
        self.d = design
        self._A = [list(map(float, row)) for row in design.A]
        self._B, self._C, self._K = (list(map(float, v)) for v in (design.B, design.C,
                                                                    design.K))
        self._noise = float(np.sqrt(design.R))
        self.reset()

    def reset(self) -> None:
        self.x = None

    def update(self, y: float, u_before: float) -> float:
        """The estimate of the output at this sample [m], from its measurement y [m] and the
        force u_before [N] that acted since the last sample."""
        C = self._C
        if self.x is None:                 # the first sample: at rest where it reads
            x = list(map(float, _rest_state(self.d, y / self._noise))) + [0.0]
        else:
            x = [sum(a * v for a, v in zip(row, self.x)) + b * u_before
                 for row, b in zip(self._A, self._B)]
        innovation = y / self._noise - sum(c * v for c, v in zip(C, x))
        x = [v + k * innovation for v, k in zip(x, self._K)]
        self.x = x
        return sum(c * v for c, v in zip(C, x)) * self._noise

    @property
    def disturbance(self) -> float:
        """The force the filter adds to the command to explain the measurements [N]."""
        return self.x[-1] * self.d.step_d if self.x is not None else 0.0


def _rest_state(d: KalmanEstimator, y: float) -> np.ndarray:
    """The model's state at rest reading y (in units of the noise): the static state per
    newton g = (I - A)^-1 B, scaled to read y, whatever force holds it there."""
    n = d.A.shape[0] - 1
    g = np.linalg.solve(np.eye(n) - d.A[:n, :n], d.B[:n])
    return g * y / float(d.C[:n] @ g)


def design_estimator(plant, Ts: float, measurement_rms: float,
                     disturbance: float) -> KalmanEstimator:
    """The filter for the continuous transfer function ``plant`` [m/N] at the control period
    Ts [s], a measurement noise of ``measurement_rms`` [m] per sample and a force
    disturbance of intensity ``disturbance`` [N/sqrt(s)]."""
    import control
    from scipy.linalg import solve_discrete_are

    if not measurement_rms > 0 or not disturbance > 0:
        raise InputError([f"estimator: the measurement noise ({measurement_rms!r} m) and "
                          f"the disturbance ({disturbance!r} N/sqrt(s)) must be > 0; without "
                          f"noise the filter is the measurement itself (estimator: none)"])
    from scipy.linalg import matrix_balance

    ss = control.c2d(control.ss(plant), Ts, method="zoh")
    A0, B0, C0 = (np.asarray(m, float) for m in (ss.A, ss.B, ss.C))
    if np.abs(np.asarray(ss.D, float)).max() > 0:
        raise InputError(["estimator: the transfer function has a direct term; the "
                          "sampled loop needs a strictly proper plant"])
    n = A0.shape[0]
    # every state in the units of the noise: the states balanced against the disturbance's
    # step (var 1) and the output in units of the noise (var 1): the Riccati and Lyapunov
    # solves are then well conditioned
    step_d, noise = disturbance * np.sqrt(Ts), float(measurement_rms)
    _, (scale, _) = matrix_balance(np.block([[A0, B0 * step_d],
                                             [C0 / noise, np.zeros((1, 1))]]),
                                   permute=False, separate=True)
    T = scale[:n] / scale[n]
    A0, B0, C0 = A0 * (1 / T)[:, None] * T, B0[:, 0] / T, C0[0] * T / noise
    A = np.zeros((n + 1, n + 1))
    A[:n, :n], A[:n, n], A[n, n] = A0, B0 * step_d, 1.0
    B = np.concatenate([B0, [0.0]])
    C = np.concatenate([C0, [0.0]])
    Q = np.zeros((n + 1, n + 1))
    Q[n, n] = 1.0
    P = solve_discrete_are(A.T, C[:, None], Q, np.eye(1))
    K = P @ C / (float(C @ P @ C) + 1.0)
    R = noise ** 2
    return KalmanEstimator(Ts, A, B, C, K, R, Q, P, step_d)


def loop_radius(est: KalmanEstimator, feedback_tf, plants) -> np.ndarray:
    """The closed-loop spectral radius, for each discrete plant (b, a) of ``plants`` (in
    z^-1, as :func:`~flexgripper.control.plants.discretize` gives), of the feedback C(z)
    (``feedback_tf``) acting on this filter's estimate instead of the measurement: the
    eigenvalues of the loop 1 + C (E_y G + E_u), in state space."""
    import control

    from .plants import z_tf

    n = est.A.shape[0]
    M = np.eye(n) - np.outer(est.K, est.C)
    F = M @ est.A
    noise = np.sqrt(est.R)             # the filter's states are in units of the noise
    # x+_k = F x+_{k-1} + M B u_{k-1} + K y_k / noise: with s_k = x+_k - K y_k / noise,
    # s_k = F s_{k-1} + F K y_{k-1} / noise + M B u_{k-1}; the estimate is noise C x+
    E = control.ss(F, np.c_[F @ est.K / noise, M @ est.B], noise * est.C[None, :],
                   np.array([[float(est.C @ est.K), 0.0]]), est.Ts)
    Cz = control.ss(feedback_tf)
    out = []
    for b, a in plants:
        G = control.ss(z_tf(b, a, est.Ts))
        loop = control.feedback(Cz * (E[0, 0] * G + E[0, 1]), 1)
        out.append(np.abs(np.linalg.eigvals(loop.A)).max())
    return np.array(out)
