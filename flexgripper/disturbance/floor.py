"""Floor vibration: the base's acceleration, from a vibration criterion or a recorded file.

The generic vibration criteria for sensitive equipment (Gordon's VC curves, as the
semiconductor and nanotechnology industries use them) bound the floor's RMS velocity in
each one-third-octave band from 1 to 80 Hz:

- VC-A 50 um/s, VC-B 25, VC-C 12.5, VC-D 6.25, VC-E 3.12 um/s (8 to 80 Hz);
- below 8 Hz, VC-A and VC-B bound the acceleration instead (260 and 130 micro-g from 4 to
  8 Hz, taken on down to 1 Hz here), VC-C to VC-E the velocity as above;
- ``workshop`` (ISO 2631-2's 800 um/s) and ``office`` (400 um/s) for less quiet sites.

A criterion's floor here sits on its curve in every band, in both in-plane axes, with
independent streams: a random-phase multisine with a line on every frequency of a 2^19
sample period (0.0019 Hz apart at 1 kHz), each band's lines of equal amplitude carrying its
mean-square velocity, made by one inverse FFT (numpy) and seeded. It is sampled every
``period`` (the device's sample period) and held: exact steps for the signal so defined. It
repeats after 2^19 samples (8.7 min at 1 kHz); bands above the Nyquist frequency are left
out (noted).

A recorded file is a CSV of ``t [s], ax [m/s^2], ay [m/s^2]`` (a header line allowed), each
sample held from its time to the next one's, zero before the first and from the last on
(noted once), sampled every ``period`` like a criterion's.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path

import numpy as np

from ..errors import InputError

__all__ = ["CRITERIA", "BANDS", "Floor", "band_velocity", "load_floor_file"]

#: criterion -> (RMS velocity per one-third-octave band [m/s], acceleration bound below
#: 8 Hz [m/s^2] or None)
CRITERIA = {
    "VC-A": (50e-6, 260e-6 * 9.80665), "VC-B": (25e-6, 130e-6 * 9.80665),
    "VC-C": (12.5e-6, None), "VC-D": (6.25e-6, None), "VC-E": (3.12e-6, None),
    "office": (400e-6, None), "workshop": (800e-6, None),
}
#: the one-third-octave bands' centre frequencies [Hz] (IEC 61260, base 10), 1 to 80 Hz
BANDS = tuple(10.0 ** (k / 10.0) for k in range(0, 20))
_PERIOD_SAMPLES = 2 ** 19             # of a criterion's multisine


def band_velocity(criterion: str, fc: float) -> float:
    """The criterion's RMS velocity in the band of centre ``fc`` [Hz] [m/s]."""
    v, a = CRITERIA[criterion]
    return a / (2.0 * math.pi * fc) if a is not None and fc < 8.0 else v


class Floor:
    """The base's acceleration (ax, ay) [m/s^2], held over each ``period`` [s]."""

    def __init__(self, source: str, seed: int, period: float, block: int = 1024):
        self.source, self.period, self.block = source, float(period), int(block)
        self.note = None
        if source in CRITERIA:
            self._cycle = self._multisine(source, int(seed))
            self._file = None
        else:
            self._file = load_floor_file(source)
            if self._file[0][0] > 0.0:
                self.note = (f"floor: {source} starts at {self._file[0][0]:g} s; the floor "
                             f"is still before")
        self._start = -1                  # the first sample index of the block held
        self._values = None

    def _multisine(self, criterion: str, seed: int) -> np.ndarray:
        """(2, n): one period of the criterion's floor acceleration at the sample instants."""
        n, T = _PERIOD_SAMPLES, self.period
        f = np.fft.rfftfreq(n, T)
        rng = np.random.default_rng([seed, 0x0F1002])
        X = np.zeros((2, f.size), complex)
        for fc in BANDS:
            band = np.flatnonzero((f >= fc * 10 ** -0.05) & (f < fc * 10 ** 0.05))
            if f[-1] < fc * 10 ** 0.05:
                self.note = (f"floor: the bands above {fc:g} Hz are beyond the Nyquist "
                             f"frequency {f[-1]:g} Hz: left out")
                break
            v = band_velocity(criterion, fc) * math.sqrt(2.0 / band.size)  # each line's peak
            phase = rng.uniform(0.0, 2.0 * math.pi, (2, band.size))
            X[:, band] = 0.5 * n * (2.0 * math.pi * f[band] * v) * np.exp(1j * phase)
        return np.fft.irfft(X, n, axis=1)

    def at(self, k: int) -> tuple:
        """The acceleration held over [k period, (k + 1) period)."""
        if not (self._start <= k < self._start + self.block) or self._values is None:
            self._start = k
            self._values = self._make(k)
        a = self._values[:, k - self._start]
        return float(a[0]), float(a[1])

    def _make(self, k0: int) -> np.ndarray:
        if self._file is None:
            return self._cycle[:, (k0 + np.arange(self.block)) % _PERIOD_SAMPLES]
        t = (k0 + np.arange(self.block)) * self.period
        ft, fa = self._file
        idx = np.searchsorted(ft, t, side="right") - 1
        out = np.zeros((2, t.size))
        ok = (idx >= 0) & (idx < ft.size - 1)     # sample i held over [t_i, t_i+1)
        out[:, ok] = fa[:, idx[ok]]
        if (t > ft[-1]).any() and "ends at" not in (self.note or ""):
            end = f"floor: {self.source} ends at {ft[-1]:g} s; the floor is still after"
            self.note = end if self.note is None else f"{self.note}; {end}"
        return out


def load_floor_file(path) -> tuple:
    """(t (n,), a (2, n)) of a CSV ``t, ax, ay``; every problem named by file and line
    (numbered from 1, a header line included)."""
    p = Path(path)
    where = f"floor: {path}"                 # (the sim parameter, then the file)
    if not p.is_file():
        raise InputError([f"{where}: no such file (give none, a criterion: "
                          f"{', '.join(CRITERIA)}, or a CSV of t [s], ax, ay [m/s^2])"])
    try:
        with p.open() as fh:
            first = fh.readline()
        header = not _numeric(first) and not any(c.isdigit() for c in first.split(",")[0])
        with warnings.catch_warnings():         # (an empty file: the message below says it)
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(p, delimiter=",", ndmin=2, skiprows=1 if header else 0)
    except (ValueError, OSError) as exc:
        raise InputError([f"{where}: not a CSV of numbers t, ax, ay: {exc}"]) from None
    if data.shape[1] != 3 or data.shape[0] < 2:
        raise InputError([f"{where}: needs 3 columns (t [s], ax, ay [m/s^2]) and 2 rows or "
                          f"more, got {data.shape[0]} x {data.shape[1]}"])
    bad = np.flatnonzero(~np.isfinite(data).all(axis=1))
    if bad.size:
        raise InputError([f"{where}: line {bad[0] + 1 + header}: not finite"])
    t = data[:, 0]
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        raise InputError([f"{where}: line {back[0] + 2 + header}: time {t[back[0] + 1]:g} s "
                          f"does not follow {t[back[0]]:g} s"])
    if np.abs(data[:, 1:]).max() > 1e3:
        raise InputError([f"{where}: an acceleration beyond 1000 m/s^2: is it in m/s^2?"])
    return t, data[:, 1:].T.copy()


def _numeric(line: str) -> bool:
    try:
        [float(x) for x in line.split(",")]
        return True
    except ValueError:
        return False
