"""Rate-independent hysteresis of a piezo stack: the Prandtl-Ishlinskii (PI) model.

H[v](t) = sum_i w_i F_{r_i}[v](t), a weighted sum of play operators of thresholds
0 = r_0 < r_1 < ... < r_{n-1}; a play's output y follows v with a backlash of 2 r:
y <- min(v + r, max(v - r, y)). With w_0 > 0 and every partial sum of the weights > 0 the
model is monotone and has an exact inverse, again a PI model (:meth:`PIModel.inverse`,
Kuhnen 2003): the compensator a controller puts in front of the stack.

Written by hand: no kept library has a PI operator, and it is twelve lines.

A stack's datasheet gives its hysteresis as the major loop's width over its stroke (10 to
15 % for soft PZT driven open loop); :meth:`PIModel.from_width` builds the model of that
width over a voltage range with thresholds spread evenly, normalised so that the major
loop's ascending branch rises by exactly the range (the stroke per volt stays the stack's
mean slope over a full cycle). It starts as a stack last driven down from its maximum to 0 V
(the bottom of a unipolar major loop), and its output is measured from there: 0 at rest.
"""

from __future__ import annotations

__all__ = ["PIModel", "InversePI"]


class PIModel:
    """A Prandtl-Ishlinskii operator in plain floats (a node calls it once per command)."""

    def __init__(self, thresholds, weights, states=None, offset: float = 0.0):
        r = [float(x) for x in thresholds]
        w = [float(x) for x in weights]
        if len(r) != len(w) or not r or r[0] != 0.0 or any(b <= a for a, b in zip(r, r[1:])):
            raise ValueError("PI model: thresholds must start at 0 and increase, one weight each")
        self.thresholds, self.weights = r, w
        self._initial = [0.0] * len(r) if states is None else [float(s) for s in states]
        self.states = list(self._initial)
        self.offset = float(offset)      # subtracted from the output

    @classmethod
    def from_width(cls, width: float, v_min: float, v_max: float, operators: int = 8):
        """The model whose major loop over [v_min, v_max] is ``width`` of its rise wide at
        mid-range, thresholds r_i = i (v_max - v_min) / (2 n), i < n, equal weights above
        r_0. Raises ValueError when the width needs a non-positive linear weight."""
        span = float(v_max) - float(v_min)
        n = int(operators)
        r = [i * span / (2 * n) for i in range(n)]
        wide = sum(min(2 * x, span - 2 * x) for x in r[1:])
        b = width * span / wide if wide else 0.0
        a = (span - b * sum(span - 2 * x for x in r[1:])) / span
        if not a > 0:
            raise ValueError(f"a major loop {width:g} of the stroke wide needs more than "
                             f"{n} operators' hysteresis can give")
        w = [a] + [b] * (n - 1)
        rest = [min(x, float(v_max) - x) for x in r]      # down from v_max to 0 V
        return cls(r, w, rest, sum(wi * y for wi, y in zip(w, rest)))

    def reset(self) -> None:
        self.states = list(self._initial)

    def __call__(self, v: float) -> float:
        """The output after the input moves (monotonically) to ``v``; the states move on
        (NaN is refused: it would leave them where they are and pass for a value)."""
        if v != v:
            raise ValueError("PI model: the input is NaN")
        out = 0.0
        s = self.states
        for i, (r, w) in enumerate(zip(self.thresholds, self.weights)):
            y = s[i]
            y = v - r if y < v - r else (v + r if y > v + r else y)
            s[i] = y
            out += w * y
        return out - self.offset

    def major_loop(self, v: float, v_min: float, v_max: float, ascending: bool) -> float:
        """The analytic major loop between v_min and v_max (after one full cycle): each play
        sits on max(v - r, v_min + r) going up and min(v + r, v_max - r) going down."""
        pairs = list(zip(self.thresholds, self.weights))
        if ascending:
            return sum(w * max(v - r, min(v_min + r, v_max - r)) for r, w in pairs) - self.offset
        return sum(w * min(v + r, max(v_max - r, v_min + r)) for r, w in pairs) - self.offset

    def inverse(self) -> "InversePI":
        """The exact inverse: a PI model of thresholds r'_i = sum_{j<=i} w_j (r_i - r_j) and
        weights w'_0 = 1/w_0, w'_i = -w_i / (W_i W_{i-1}) with W_i = sum_{j<=i} w_j, its
        states those that invert the current ones (so H^-1[H[v]] = v from here on), on the
        output plus the offset."""
        r, w, y = self.thresholds, self.weights, self.states
        W = [sum(w[:i + 1]) for i in range(len(w))]
        if any(x <= 0 for x in W):
            raise ValueError("PI model: not invertible (a partial sum of weights is <= 0)")
        rp = [sum(w[j] * (r[i] - r[j]) for j in range(i + 1)) for i in range(len(r))]
        wp = [1.0 / w[0]] + [-w[i] / (W[i] * W[i - 1]) for i in range(1, len(w))]
        yp = [sum(w[j] * y[i] for j in range(i + 1)) + sum(w[j] * y[j]
              for j in range(i + 1, len(w))) for i in range(len(w))]
        return InversePI(PIModel(rp, wp, yp), self.offset)


class InversePI:
    """v = H^-1[h]: the voltage that gives the output h (a controller's compensator)."""

    def __init__(self, model: PIModel, offset: float):
        self.model, self.offset = model, offset

    def __call__(self, h: float) -> float:
        return self.model(h + self.offset)

    def reset(self) -> None:
        self.model.reset()
