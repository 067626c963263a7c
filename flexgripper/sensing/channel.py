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


def _hold_weights(u: np.ndarray):
    """(a, b, c) of y_k = a y_{k-1} + b x_{k-1} + c x_k: a first-order lag w_c over a step
    u = w_c dt with x linear between the samples."""
    a = np.exp(-u)
    one_minus_a = -np.expm1(-u)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(u > 1e-6, (one_minus_a - u * a) / np.where(u > 0, u, 1.0), 0.5 * u)
    return a, b, one_minus_a - b


class Chain:
    """k channels of one kind of sensor (arrays of length k for each parameter)."""

    def __init__(self, name: str, seed: int, density, bandwidth, span, bits, latency,
                 bias, drift, ideal: bool = False):
        def arr(v):
            return np.asarray(v, dtype=float).reshape(-1)

        self.density, self.bandwidth, self.span = arr(density), arr(bandwidth), arr(span)
        self.k = self.density.size
        self.bits = np.asarray(bits, dtype=int).reshape(-1)
        self.latency = int(np.max(latency)) if self.k else 0
        self.bias, self.drift = arr(bias), arr(drift)
        self.ideal = ideal
        self.w = 2 * math.pi * self.bandwidth
        self.sigma = self.density * np.sqrt(math.pi * self.bandwidth / 2.0)   # stationary
        with np.errstate(over="ignore"):
            self.q = np.where(self.bits > 0, self.span / np.exp2(self.bits), 0.0)
            self.top = np.where(self.bits > 0, np.exp2(self.bits - 1) - 1, 0.0)
        self.seed = (int(seed), zlib.crc32(name.encode()))
        self.out_of_range = np.zeros(self.k, dtype=int)
        self._lat = [int(v) for v in np.broadcast_to(latency, (self.k,))]
        self.reset()

    def reset(self) -> None:
        """Back to the first sample (the noise stream goes on)."""
        if not hasattr(self, "rng"):
            self.rng = np.random.Generator(np.random.PCG64(list(self.seed)))
            self._normals, self._next = np.empty((0, self.k)), 0
        self.t = None
        self.s = self.x = self.e = None
        self.history = deque(maxlen=self.latency + 1)

    def _normal(self) -> np.ndarray:
        if self._next == len(self._normals):
            self._normals, self._next = self.rng.standard_normal((_BLOCK, self.k)), 0
        self._next += 1
        return self._normals[self._next - 1]

    def read(self, t: float, truth) -> np.ndarray:
        """The channels' readings at time t [s] of the quantities ``truth`` (k values)."""
        truth = np.asarray(truth, dtype=float)
        if self.ideal:
            return truth
        x = truth + self.bias + self.drift * t
        if self.t is None:                # a sensor settled on the first value
            self.s, self.e = x, self.sigma * self._normal()
        elif t > self.t:
            a, b, c = _hold_weights(self.w * (t - self.t))
            self.s = a * self.s + b * self.x + c * x
            self.e = a * self.e + self.sigma * np.sqrt(-np.expm1(-2 * self.w * (t - self.t))) \
                * self._normal()
        self.t, self.x = t, x
        value = self._convert(self.s + self.e)
        self.history.append(value)
        if self.latency == 0:
            return value
        return np.array([self.history[max(0, len(self.history) - 1 - L)][i]
                         for i, L in enumerate(self._lat)])

    def _convert(self, y: np.ndarray) -> np.ndarray:
        """Clip to the range and round to the ADC's counts."""
        half = 0.5 * self.span
        over = np.abs(y) > half
        if over.any():
            self.out_of_range += over
            y = np.clip(y, -half, half)
        quantised = self.bits > 0
        if quantised.any():
            code = np.clip(np.round(y / np.where(quantised, self.q, 1.0)), -self.top - 1,
                           self.top)
            y = np.where(quantised, code * self.q, y)
        return y

    @property
    def resolution(self) -> np.ndarray:
        """RMS of a reading at rest: the sampled noise and the ADC's quantisation [unit]."""
        return reading_rms(self.density, self.bandwidth, self.span, self.bits)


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
