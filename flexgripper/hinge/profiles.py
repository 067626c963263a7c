"""Flexure-hinge profiles t(x): the in-plane thickness along the hinge axis [m].

A hinge lies along x from its fixed end (x = 0) to its free end (x = length), symmetric about
its axis: the material occupies |y| <= t(x)/2. Each constructor checks its geometry and
raises :class:`~flexgripper.errors.InputError` naming the parameter that is wrong.

Profiles (Lobontiu 2003, ch. 2; the paper's section 2):

- ``right_circular(radius, thickness)``: two circular notches of radius r, length 2r.
- ``corner_filleted(length, radius, thickness)``: a leaf of thickness t with fillets of
  radius r at both ends, total length l >= 2r; l = 2r is the right-circular hinge.
- ``elliptical(semi_axis_x, semi_axis_y, thickness)``: elliptical notches, length 2a.
- ``parabolic(length, thickness, end_thickness)``: t(x) = t + (t_e - t) (2x/l - 1)^2.
- ``leaf(length, thickness)``: constant thickness.
- ``tabulated(x, t)``: measured or designed profile, shape-preserving (PCHIP) interpolation.
- ``from_function(f, length)``: any vectorised callable t(x).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..errors import InputError, Problems
from ..validate import length, number

__all__ = ["Profile", "right_circular", "corner_filleted", "elliptical", "parabolic", "leaf",
           "tabulated", "from_function", "make_profile", "PROFILE_TYPES", "PROFILE_PARAMETERS"]


@dataclass(frozen=True)
class Profile:
    """A hinge profile: t(x) on [0, length], plus what the numerics need to know about it.

    ``breakpoints`` are the interior x where t(x) is not smooth (fillet tangency points);
    ``neck`` is the x of the thinnest section; ``notch_radius`` is the radius of curvature of
    each notch surface at the neck (``inf`` for a flat neck).
    """

    kind: str
    params: tuple
    length: float
    thickness_fn: Callable[[np.ndarray], np.ndarray] = field(repr=False, compare=False)
    breakpoints: tuple = ()
    neck: float = 0.0
    notch_radius: float = math.inf

    def t(self, x):
        """Thickness t(x) [m] (vectorised)."""
        return self.thickness_fn(np.asarray(x, dtype=float))

    @property
    def min_thickness(self) -> float:
        return float(self.t(self.neck))

    @property
    def end_thickness(self) -> float:
        return float(max(self.t(0.0), self.t(self.length)))

    def describe(self) -> str:
        items = ", ".join(f"{k}={v:.6g} m" for k, v in self.params)
        return f"{self.kind}({items})"

    def param(self, name: str) -> float:
        return dict(self.params)[name]


def _check(problems: Problems, name: str, value, positive: bool = True) -> float:
    v = (length(problems, name, value) if positive else
         number(problems, name, value, positive=False))
    return math.nan if v is None else v


def _circular_notch(t: float, r: float, u):
    """Thickness of a circular notch of radius r, neck t, at distance u from its centre."""
    return t + 2.0 * (r - np.sqrt(np.maximum(r * r - u * u, 0.0)))


def right_circular(radius: float, thickness: float) -> Profile:
    """Right-circular hinge: t(x) = t + 2 (r - sqrt(r^2 - (x - r)^2)), 0 <= x <= 2r."""
    p = Problems("right_circular hinge")
    r = _check(p, "radius", radius)
    t = _check(p, "thickness", thickness)
    p.raise_if_any()
    return Profile("right_circular", (("radius", r), ("thickness", t)), 2.0 * r,
                   lambda x: _circular_notch(t, r, x - r), (), r, r)


def corner_filleted(length: float, radius: float, thickness: float) -> Profile:
    """Corner-filleted hinge: a leaf of thickness t with fillets of radius r, total length l.

    l includes both fillets (the paper's convention), so l = 2r gives the right-circular
    hinge.
    """
    p = Problems("corner_filleted hinge")
    l = _check(p, "length", length)
    r = _check(p, "radius", radius)
    t = _check(p, "thickness", thickness)
    if not p and 2.0 * r > l * (1.0 + 1e-12):
        p.add("radius", f"the two fillets (2 x {r:g} m) are longer than the hinge "
                        f"(length {l:g} m); need length >= 2 radius")
    p.raise_if_any()
    r = min(r, l / 2.0)

    def fn(x):
        u = np.where(x < r, x - r, np.where(x > l - r, x - (l - r), 0.0))
        return _circular_notch(t, r, u)

    flat = l - 2.0 * r
    bps = (r, l - r) if flat > 1e-12 * l else ()
    return Profile("corner_filleted", (("length", l), ("radius", r), ("thickness", t)), l, fn,
                   bps, l / 2.0, math.inf if flat > 1e-12 * l else r)


def elliptical(semi_axis_x: float, semi_axis_y: float, thickness: float) -> Profile:
    """Elliptical hinge: notches with semi-axes a (along x) and b (depth), length 2a."""
    p = Problems("elliptical hinge")
    a = _check(p, "semi_axis_x", semi_axis_x)
    b = _check(p, "semi_axis_y", semi_axis_y)
    t = _check(p, "thickness", thickness)
    p.raise_if_any()

    def fn(x):
        s = np.clip((x - a) / a, -1.0, 1.0)
        return t + 2.0 * b * (1.0 - np.sqrt(1.0 - s * s))

    return Profile("elliptical", (("semi_axis_x", a), ("semi_axis_y", b), ("thickness", t)),
                   2.0 * a, fn, (), a, a * a / b)


def parabolic(length: float, thickness: float, end_thickness: float) -> Profile:
    """Parabolic hinge: t(x) = t + (t_e - t) (2x/l - 1)^2 (Lobontiu et al. 2002)."""
    p = Problems("parabolic hinge")
    l = _check(p, "length", length)
    t = _check(p, "thickness", thickness)
    te = _check(p, "end_thickness", end_thickness)
    if not p and te <= t:
        p.add("end_thickness", f"must be greater than thickness ({t:g} m), got {te:g} m")
    p.raise_if_any()
    c = te - t
    return Profile("parabolic", (("length", l), ("thickness", t), ("end_thickness", te)), l,
                   lambda x: t + c * (2.0 * x / l - 1.0) ** 2, (), l / 2.0,
                   l * l / (4.0 * c))


def leaf(length: float, thickness: float) -> Profile:
    """Leaf hinge (prismatic beam): constant thickness t over length l."""
    p = Problems("leaf hinge")
    l = _check(p, "length", length)
    t = _check(p, "thickness", thickness)
    p.raise_if_any()
    return Profile("leaf", (("length", l), ("thickness", t)), l,
                   lambda x: np.full_like(np.asarray(x, dtype=float), t), (), l / 2.0)


def _finish_custom(kind: str, fn, length: float, params: tuple, problems: Problems) -> Profile:
    xs = np.linspace(0.0, length, 2001)
    try:
        ts = np.asarray(fn(xs), dtype=float)
    except Exception as exc:  # a user callable may fail in any way
        problems.add("function", f"could not be evaluated on [0, {length:g}] m: {exc}")
        problems.raise_if_any()
    if ts.shape != xs.shape:
        problems.add("function", f"must return one thickness per x (shape {xs.shape}), "
                                 f"got shape {ts.shape}")
    elif not np.all(np.isfinite(ts)):
        bad = xs[~np.isfinite(ts)][0]
        problems.add("thickness", f"is not finite at x = {bad:g} m")
    elif np.any(ts <= 0.0):
        bad = xs[ts <= 0.0][0]
        problems.add("thickness", f"must be > 0 everywhere, is {fn(np.array([bad]))[0]:g} m "
                                  f"at x = {bad:g} m")
    problems.raise_if_any()
    neck = float(xs[np.argmin(ts)])
    # Radius of curvature of each surface y = t/2 at the neck: rho = 2 / t''.
    h = length * 1e-3
    lo, hi = max(neck - h, 0.0), min(neck + h, length)
    mid = 0.5 * (lo + hi)
    t2 = float((fn(np.array([hi]))[0] - 2 * fn(np.array([mid]))[0] + fn(np.array([lo]))[0])
               / (0.5 * (hi - lo)) ** 2)
    rho = 2.0 / t2 if t2 > 1e-9 / length else math.inf
    return Profile(kind, params, length, fn, (), neck, rho)


def tabulated(x, t) -> Profile:
    """Profile given as a table of (x [m], t [m]); x from 0 to the hinge length.

    Interpolated with scipy's PCHIP, which is shape-preserving: it never overshoots the
    table, so a positive table gives a positive profile.
    """
    from scipy.interpolate import PchipInterpolator

    p = Problems("tabulated hinge")
    try:
        xa = np.asarray(x, dtype=float).ravel()
        ta = np.asarray(t, dtype=float).ravel()
    except (TypeError, ValueError, OverflowError) as exc:
        p.add("table", f"x and t must be numbers: {exc}")
        p.raise_if_any()
    if xa.size != ta.size:
        p.add("table", f"x has {xa.size} values, t has {ta.size}")
    elif xa.size < 3:
        p.add("table", f"needs at least 3 points, got {xa.size}")
    elif not (np.all(np.isfinite(xa)) and np.all(np.isfinite(ta))):
        p.add("table", "x and t must be finite")
    elif abs(xa[0]) > 1e-15:
        p.add("table.x", f"must start at 0 (the fixed end), starts at {xa[0]:g} m")
    elif np.any(np.diff(xa) <= 0):
        i = int(np.argmax(np.diff(xa) <= 0))
        p.add(f"table.x[{i + 1}]", "must be strictly increasing")
    elif np.any(ta <= 0):
        i = int(np.argmax(ta <= 0))
        p.add(f"table.t[{i}]", f"must be > 0, got {ta[i]:g} m")
    p.raise_if_any()
    interp = PchipInterpolator(xa, ta)
    length = float(xa[-1])
    return _finish_custom("tabulated", lambda xx: interp(np.clip(xx, 0.0, length)), length,
                          (("length", length),), p)


def from_function(fn: Callable, length: float) -> Profile:
    """Profile from a vectorised callable t(x) [m] on [0, length]."""
    p = Problems("custom hinge")
    l = _check(p, "length", length)
    p.raise_if_any()
    return _finish_custom("function", fn, l, (("length", l),), p)


PROFILE_TYPES = {
    "right_circular": right_circular,
    "corner_filleted": corner_filleted,
    "elliptical": elliptical,
    "parabolic": parabolic,
    "leaf": leaf,
}

#: The geometric parameters each profile type takes (all in m).
PROFILE_PARAMETERS = {
    "right_circular": ("radius", "thickness"),
    "corner_filleted": ("length", "radius", "thickness"),
    "elliptical": ("semi_axis_x", "semi_axis_y", "thickness"),
    "parabolic": ("length", "thickness", "end_thickness"),
    "leaf": ("length", "thickness"),
}


def make_profile(kind: str, **params) -> Profile:
    """A profile by type name and keyword parameters; unknown or missing ones are named."""
    if kind == "tabulated":
        return tabulated(params.get("x"), params.get("t"))
    if kind not in PROFILE_TYPES:
        raise InputError([f"type: unknown hinge type {kind!r} (known: "
                          f"{', '.join(list(PROFILE_TYPES) + ['tabulated'])})"])
    wanted = PROFILE_PARAMETERS[kind]
    p = Problems(f"{kind} hinge")
    for name in params:
        if name not in wanted:
            p.add(name, f"is not a parameter of a {kind} hinge (it takes {', '.join(wanted)})")
    for name in wanted:
        if params.get(name) is None:
            p.add(name, "is required")
    p.raise_if_any()
    return PROFILE_TYPES[kind](**{k: params[k] for k in wanted})
