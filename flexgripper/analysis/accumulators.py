"""Streaming accumulators of the replay analysis: each takes one value at a time in
constant memory (fixed-size picture, running statistics, quantiles from a histogram, the
force held between commands)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["Envelope", "Quantiles", "Stats", "Held"]


class Envelope:
    """A fixed-size picture of a long signal: bins of consecutive samples with their first
    time, min, max and mean. Up to ``capacity`` bins; when full, neighbours are merged and
    each bin covers twice as many samples, so the memory is fixed and the picture uniform.
    Written here because plotting libraries decimate only data already in memory."""

    def __init__(self, capacity: int = 4096):
        self.capacity = int(capacity)
        self.width = 1                     # samples per bin
        self._t = np.empty(capacity)
        self._lo = np.empty(capacity)
        self._hi = np.empty(capacity)
        self._sum = np.empty(capacity)
        self._n = np.zeros(capacity, dtype=np.int64)
        self._stored = 0
        self.count = 0
        self._open = 0                     # samples in the bin being filled
        self._ot = self._olo = self._ohi = self._osum = 0.0

    def add(self, t: float, y: float) -> None:
        # the bin being filled is kept in plain floats (a numpy element costs 0.1 us a touch)
        self.count += 1
        if self._open >= self.width:           # full: into the arrays, merged when full
            self._store_open()
        if not self._open:
            self._ot, self._olo, self._ohi, self._osum, self._open = t, y, y, y, 1
            return
        if y < self._olo:
            self._olo = y
        if y > self._ohi:
            self._ohi = y
        self._osum += y
        self._open += 1

    def _store_open(self) -> None:
        b = self._stored
        self._t[b], self._lo[b], self._hi[b] = self._ot, self._olo, self._ohi
        self._sum[b], self._n[b] = self._osum, self._open
        self._stored = b + 1
        self._open = 0
        if self._stored == self.capacity:
            self._merge()

    def extend(self, ts, ys) -> None:
        """:meth:`add` of each (t, y) in turn, a stretch at a time: the same bins to the bit
        (a bin's first minimum and maximum by argmin/argmax, its sum accumulated in order
        by cumsum); a stretch with a value that is not finite goes sample by sample."""
        ts, ys = np.asarray(ts, dtype=float), np.asarray(ys, dtype=float)
        i, n = 0, ys.size
        if not np.isfinite(ys).all():
            for t, y in zip(ts.tolist(), ys.tolist()):
                self.add(t, y)
            return
        while i < n:
            if 0 < self._open < self.width:          # the open bin takes what it holds
                k = min(n - i, self.width - self._open)
                self._fold(ys[i:i + k])
                i += k
                continue
            if self._open:                            # full, and a sample follows
                self._store_open()
            if (n - i) // self.width >= 2 and self._stored < self.capacity:
                i = self._whole_bins(ts, ys, i)
            else:                                     # the next bin opened
                self.add(float(ts[i]), float(ys[i]))
                i += 1

    def _fold(self, seg) -> None:
        lo, hi = seg[int(np.argmin(seg))], seg[int(np.argmax(seg))]
        if lo < self._olo:
            self._olo = float(lo)
        if hi > self._ohi:
            self._ohi = float(hi)
        self._osum = float(np.cumsum(np.concatenate(([self._osum], seg)))[-1])
        self._open += seg.size
        self.count += seg.size

    def _whole_bins(self, ts, ys, i: int) -> int:
        """Bins of whole stretches from sample i, each stored as add stores it once the
        next opens (up to a merge); the index after them."""
        w = self.width
        q = min((ys.size - i) // w - 1, self.capacity - self._stored)
        block = ys[i:i + q * w].reshape(q, w)
        rows, b = np.arange(q), self._stored
        self._t[b:b + q] = ts[i:i + q * w:w]
        self._lo[b:b + q] = block[rows, np.argmin(block, axis=1)]
        self._hi[b:b + q] = block[rows, np.argmax(block, axis=1)]
        self._sum[b:b + q] = np.cumsum(block, axis=1)[:, -1]
        self._n[b:b + q] = w
        self._stored, self.count = b + q, self.count + q * w
        if self._stored == self.capacity:
            self._merge()
        return i + q * w

    @property
    def bins(self) -> int:
        """Bins so far, the one being filled included (at most ``capacity``)."""
        return self._stored + (self._open > 0)

    def _merge(self) -> None:
        h = self._stored // 2
        sl = slice(0, 2 * h)
        self._t[:h] = self._t[sl][0::2]
        self._lo[:h] = np.minimum(self._lo[sl][0::2], self._lo[sl][1::2])
        self._hi[:h] = np.maximum(self._hi[sl][0::2], self._hi[sl][1::2])
        self._sum[:h] = self._sum[sl][0::2] + self._sum[sl][1::2]
        self._n[:h] = self._n[sl][0::2] + self._n[sl][1::2]
        if self._stored % 2:                  # an odd last bin stays on its own
            for a in (self._t, self._lo, self._hi, self._sum, self._n):
                a[h] = a[self._stored - 1]
            h += 1
        self._stored = h
        self.width *= 2

    def arrays(self) -> dict:
        """The bins so far (the one being filled last): t, min, max, mean."""
        n, k = self._stored, int(self._open > 0)
        out = {"t": np.r_[self._t[:n], [self._ot] * k],
               "min": np.r_[self._lo[:n], [self._olo] * k],
               "max": np.r_[self._hi[:n], [self._ohi] * k]}
        counts = np.r_[self._n[:n], [self._open] * k]
        out["mean"] = np.r_[self._sum[:n], [self._osum] * k] / counts
        return out


class Quantiles:
    """Quantiles of positive values (sample intervals [s]) from a fixed histogram: 200 bins
    per decade from 1e-7 to 1e3 (1.2 % wide, the value placed in its bin by rank), in
    constant memory. The RMS of intervals is ruled by rare stalls; these say what a
    typical one is."""

    PER_DECADE, LO, DECADES = 200, -7, 10

    def __init__(self):
        size = self.PER_DECADE * self.DECADES + 2
        self.counts = np.zeros(size, dtype=np.int64)
        self.lo, self.hi = np.full(size, np.inf), np.full(size, -np.inf)

    def add(self, x: float) -> None:
        if x > 0:
            k = int(math.floor((math.log10(x) - self.LO) * self.PER_DECADE)) + 1
            k = min(max(k, 0), self.counts.size - 1)
            self.counts[k] += 1
            self.lo[k], self.hi[k] = min(self.lo[k], x), max(self.hi[k], x)

    def quantile(self, q: float) -> float | None:
        """The q-quantile; exact when its bin holds one value (a clock's exact period)."""
        n = int(self.counts.sum())
        if n == 0:
            return None
        cum = np.cumsum(self.counts)
        k = int(np.searchsorted(cum, q * n, side="left"))
        before = cum[k] - self.counts[k]
        frac = (q * n - before) / self.counts[k]
        return float(self.lo[k] + min(max(frac, 0.0), 1.0) * (self.hi[k] - self.lo[k]))


class Stats:
    """Running count, mean, RMS, peak |x| (Welford for the variance)."""

    __slots__ = ("n", "mean", "m2", "sq", "peak", "lo", "hi")

    def __init__(self):
        self.n, self.mean, self.m2, self.sq = 0, 0.0, 0.0, 0.0
        self.peak, self.lo, self.hi = 0.0, math.inf, -math.inf

    def add(self, x: float) -> None:
        self.n += 1
        d = x - self.mean
        self.mean += d / self.n
        self.m2 += d * (x - self.mean)
        self.sq += x * x
        ax = abs(x)
        if ax > self.peak:
            self.peak = ax
        if x < self.lo:
            self.lo = x
        if x > self.hi:
            self.hi = x

    @property
    def std(self) -> float:
        return math.sqrt(self.m2 / (self.n - 1)) if self.n > 1 else math.nan

    @property
    def rms(self) -> float:
        return math.sqrt(self.sq / self.n) if self.n else math.nan


class Held:
    """One actuator's commands: their statistics, and the force held from one to the next."""

    __slots__ = ("stats", "variation", "sq_time", "last")

    def __init__(self):
        self.stats, self.variation, self.sq_time, self.last = Stats(), 0.0, 0.0, None

    def add(self, x: float, since_last: float) -> None:
        self.stats.add(x)
        if self.last is not None:
            self.variation += abs(x - self.last)
            self.sq_time += self.last * self.last * since_last
        self.last = x
