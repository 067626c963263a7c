"""A sensor's measurement chain, sample by sample, for any number of channels at once.

For each channel, at sample instants t_k (any spacing: a jittering timer is exact too):

1. the quantity plus its bias and linear drift, x(t) = truth + bias + drift t;
2. the sensor's first-order response (bandwidth f_c) to x, taken as linear between samples
   (first-order hold: exact for a ramp, and a pure lag of 1/(2 pi f_c) for f_c far above
   the sample rate);
3. plus the sensor's noise: white noise of one-sided density n through the same first-order
   response, sampled exactly (an Ornstein-Uhlenbeck process: variance n^2 pi f_c / 2 at
   every sample, correlation exp(-2 pi f_c dt) between samples). The noise is not
   band-limited to the sample rate: what lies above Nyquist folds back, as on a bench
   without an anti-aliasing filter (the datasheet's RMS resolution at its bandwidth is the
   sampled noise);
4. clipped to the range, centred on zero, and rounded to the ADC's counts (a two's-complement
   converter: zero reads zero);
5. delayed by ``latency`` samples.

The noise comes from a numpy PCG64 generator seeded from the run's seed and the sensor's
name, so one seed gives one run whatever else is measured.
"""

from __future__ import annotations

import math
import zlib
from collections import deque

import numpy as np

__all__ = ["Chain", "ou_spectrum", "reading_rms"]

_BLOCK = 1024                 # normals drawn at once (a draw per sample costs a microsecond)


def _hold_weights(u: float) -> tuple:
    """(a, b, c) of y_k = a y_{k-1} + b x_{k-1} + c x_k: a first-order lag w_c over a step
    u = w_c dt with x linear between the samples."""
    a = math.exp(-u)
    one_minus_a = -math.expm1(-u)
    b = (one_minus_a - u * a) / u if u > 1e-6 else 0.5 * u
    return a, b, one_minus_a - b


class Chain:
    """k channels of one kind of sensor (a value per channel for each parameter).

    Plain floats channel by channel: a sample of one to three channels costs a few
    microseconds this way, and ten times that through numpy's per-call overhead."""

    def __init__(self, name: str, seed: int, density, bandwidth, span, bits, latency,
                 bias, drift, ideal: bool = False):
        def floats(v):
            return [float(x) for x in np.asarray(v, dtype=float).reshape(-1)]

        self.density, self.bandwidth, self.span = floats(density), floats(bandwidth), \
            floats(span)
        self.k = len(self.density)
        self.bits = [int(b) for b in np.asarray(bits, dtype=int).reshape(-1)]
        self._lat = [int(v) for v in np.broadcast_to(latency, (self.k,))]
        self.latency = max(self._lat, default=0)
        self.bias, self.drift = floats(bias), floats(drift)
        self.ideal = ideal
        self.w = [2 * math.pi * f for f in self.bandwidth]
        self.sigma = [n * math.sqrt(math.pi * f / 2.0)                  # stationary
                      for n, f in zip(self.density, self.bandwidth)]
        self.q = [s / 2.0 ** b if b > 0 else 0.0 for s, b in zip(self.span, self.bits)]
        self.top = [2.0 ** (b - 1) - 1 if b > 0 else 0.0 for b in self.bits]
        self.seed = (int(seed), zlib.crc32(name.encode()))
        self._out = [0] * self.k
        self._channels = list(zip(self.bias, self.drift, self.sigma,
                                  [0.5 * v for v in self.span], self.q, self.top))
        # the step's weights (a, b, c, noise gain) of a first sample (settled on its value,
        # the noise at its stationary level) and of no time passed (the filter holds)
        self._first = self._merged([(0.0, 0.0, 1.0, 1.0)] * self.k)
        self._hold = self._merged([(1.0, 0.0, 0.0, 0.0)] * self.k)
        self._weights = {}                # step length -> its _merged weights
        self.rng = np.random.Generator(np.random.PCG64(list(self.seed)))
        self._normals, self._next = [], 0
        self.reset()
        if not ideal and self.latency == 0 and self.k:   # the usual chain: read() in one
            self.read = _straight_read(self)            # straight line (see there)

    @property
    def out_of_range(self) -> np.ndarray:
        """Readings clipped at the range, per channel."""
        return np.array(self._out, dtype=int)

    def reset(self) -> None:
        """Back to the first sample (the noise stream goes on)."""
        self.t = None
        self._state = [(0.0, 0.0, 0.0)] * self.k     # per channel: response, x, noise
        self.history = deque(maxlen=self.latency + 1)

    def _normal_block(self) -> None:
        """The next block of the noise's standard normals (the stream in blocks: a draw per
        sample costs a microsecond)."""
        self._normals, self._next = self.rng.standard_normal((_BLOCK, self.k)).tolist(), 0

    def _merged(self, weights) -> list:
        """Per channel, its constants with a step's weights (a, b, c, noise gain m):
        (bias, drift, half range, count, lowest count, top count, a, b, c, sigma m)."""
        return [(b, dr, half, q, -top - 1, top, a, wb, wc, g * m)
                for (b, dr, g, half, q, top), (a, wb, wc, m) in zip(self._channels, weights)]

    def _step_weights(self, dt: float) -> list:
        """The merged weights of a step of dt not in the cache, cached."""
        got = self._merged([_hold_weights(w * dt) + (math.sqrt(-math.expm1(-2 * w * dt)),)
                            for w in self.w])
        if len(self._weights) > 64:       # a jittering clock: keep the cache small
            self._weights.clear()
        self._weights[dt] = got
        return got

    def read(self, t: float, truth) -> list:
        """The channels' readings at time t [s] of the quantities ``truth`` (k values)."""
        if self.ideal:
            return [float(v) for v in truth]
        if self.t is None:
            W = self._first
        elif t > self.t:                  # (the step's weights, cached by its length)
            W = self._weights.get(t - self.t) or self._step_weights(t - self.t)
        else:
            W = self._hold
        if self._next == len(self._normals):
            self._normal_block()
        self._next += 1
        value = self._advance(t, truth, self._normals[self._next - 1], W)
        if self.latency == 0:
            return value
        h = self.history
        h.append(value)
        return [h[max(0, len(h) - 1 - L)][i] for i, L in enumerate(self._lat)]

    def _advance(self, t: float, truth, xi, W) -> list:
        """The readings at t, from the last sample's state by the weights W (merged with
        the channels' constants): steps 1 to 4 of the module's list, channel by channel in
        one pass (what a sample costs)."""
        state, value, out = [], [], self._out
        for i, (v, (b, dr, half, q, lo, top, a, wb, wc, gm), (s0, x0, e0), n) in \
                enumerate(zip(truth, W, self._state, xi)):
            xn = float(v) + b + dr * t
            sn = a * s0 + wb * x0 + wc * xn
            en = a * e0 + gm * n
            y = sn + en
            if y > half or y < -half:
                out[i] += 1
                y = half if y > 0 else -half
            if q:
                y = min(max(round(y / q), lo), top) * q
            state.append((sn, xn, en))
            value.append(y)
        self.t, self._state = t, state
        return value

    @property
    def resolution(self) -> np.ndarray:
        """RMS of a reading at rest: the sampled noise and the ADC's quantisation [unit]."""
        return reading_rms(self.density, self.bandwidth, self.span, self.bits)


def _straight_read(chain: Chain):
    """``chain.read`` for a chain without latency, as one straight-line function of its k
    channels: :meth:`Chain._advance`'s arithmetic operation for operation, each channel's
    constants (bias, drift, range, ADC) bound by name and the step's weights unpacked, so
    that a sample of one channel costs a third of the loop's (test_sensing: the same
    readings, bit for bit, as the loop's)."""
    names: dict = {}
    lines = ["def read(t, truth):"]
    lines += straight_lines(chain, "c", [f"truth[{i}]" for i in range(chain.k)], names)
    lines.append("    return [" + ", ".join(f"c_y{i}" for i in range(chain.k)) + "]")
    return compiled(lines, names)["read"]


def straight_lines(chain: Chain, name: str, truth: list, names: dict) -> list:
    """The body lines of :func:`_straight_read` for ``chain``, bound as ``name`` in
    ``names`` (with its constants), reading the expressions ``truth`` at ``t``: its
    readings are left in ``{name}_y0`` ... (a caller may join several chains' in one
    function)."""
    p = name
    names.update({p: chain})
    lines = [f"    last = {p}.t",
             "    if last is None:",
             f"        W = {p}._first",
             "    elif t > last:",
             f"        W = {p}._weights.get(t - last) or {p}._step_weights(t - last)",
             "    else:",
             f"        W = {p}._hold",
             f"    n = {p}._next",
             f"    if n == len({p}._normals):",
             f"        {p}._normal_block()",
             "        n = 0",
             f"    {p}._next = n + 1",
             f"    xi = {p}._normals[n]",
             f"    st = {p}._state"]
    for i, (b, dr, _, half, q, top) in enumerate(chain._channels):
        c = f"{p}_{i}"
        names.update({f"B{c}": b, f"DR{c}": dr, f"H{c}": half, f"Q{c}": q, f"TOP{c}": top,
                      f"LO{c}": -top - 1})
        y = f"{p}_y{i}"
        lines += [f"    _, _, _, _, _, _, a, wb, wc, gm = W[{i}]",
                  f"    s0, x0, e0 = st[{i}]",
                  f"    xn{c} = float({truth[i]}) + B{c} + DR{c} * t",
                  f"    sn{c} = a * s0 + wb * x0 + wc * xn{c}",
                  f"    en{c} = a * e0 + gm * xi[{i}]",
                  f"    {y} = sn{c} + en{c}",
                  f"    if {y} > H{c} or {y} < -H{c}:",
                  f"        {p}._out[{i}] += 1",
                  f"        {y} = H{c} if {y} > 0 else -H{c}"]
        if q:
            # min(max(round(y / q), lo), top) * q, the builtins' choices as comparisons
            lines += [f"    r = round({y} / Q{c})",
                      f"    r = LO{c} if LO{c} > r else r",
                      f"    {y} = (TOP{c} if TOP{c} < r else r) * Q{c}"]
    states = ", ".join(f"(sn{p}_{i}, xn{p}_{i}, en{p}_{i})" for i in range(chain.k))
    lines += [f"    {p}.t = t", f"    {p}._state = [{states}]"]
    return lines


def compiled(lines: list, names: dict) -> dict:
    """The namespace of ``lines`` run as Python with ``names`` (and the builtins the
    straight lines call)."""
    names.update({"round": round, "float": float})
    exec("\n".join(lines), names)          # noqa: S102 -- the source is built by this module
    return names


def reading_rms(density, bandwidth, span, bits):
    """RMS of a reading at rest [unit]: the sampled noise (density^2 pi bandwidth / 2) and the
    ADC's counts (q^2 / 12, q = span / 2^bits; none for 0 bits)."""
    bits = np.asarray(bits)
    q = np.where(bits > 0, np.asarray(span, float) / np.exp2(np.where(bits > 0, bits, 0)), 0.0)
    return np.sqrt(np.asarray(density, float) ** 2 * np.pi * np.asarray(bandwidth, float) / 2
                   + q ** 2 / 12.0)


def ou_spectrum(f, density: float, bandwidth: float, dt: float) -> np.ndarray:
    """One-sided power spectral density [unit^2/Hz] of the sampled noise of a channel at
    frequencies f [Hz] below Nyquist, sampled every dt: an AR(1) sequence of variance
    density^2 pi bandwidth / 2 and coefficient a = exp(-2 pi bandwidth dt)."""
    a = math.exp(-2 * math.pi * bandwidth * dt)
    var = density ** 2 * math.pi * bandwidth / 2.0
    z = np.exp(-2j * math.pi * np.asarray(f, float) * dt)
    return 2 * dt * var * (1 - a * a) / np.abs(1 - a * z) ** 2
