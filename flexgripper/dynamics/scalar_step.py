"""The cached step of a small model (up to ``SCALAR_MODES`` integrated modes) in Python
floats, as one straight-line function per model size.

Why generated: at a step of a microsecond, a loop over the modes (its tuples unpacked, its
lists built and copied back into the state) costs more than the arithmetic, and numpy's
per-call overhead more again. :func:`scalar_stepper` writes the unrolled step for m modes
once (what :func:`collections.namedtuple` does for its classes), with the step's
transition bound in as constants and the state written back through a memoryview.

What it computes is :meth:`Simulator.step`'s cached step, operation for operation: each
mode's 2 x 2 exact transition plus its share of the held force, and the bound of
:meth:`Engine.stress_bound` on the stress inside the step; the stress at the checked
instants (the rows ``Ssub``, from the state at the start of the step) is evaluated only
when that bound passes the peak so far, so the peak is the one the instants give.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["scalar_stepper", "held_force"]

_SOURCE = {}                           # m -> the step's source, made once per size


def _source(m: int) -> str:
    """The step of m modes: ``step(sim) -> peak`` over the constants C0_i .. C5_i (the
    transition E00 E01 E10 E11, 1 / w, the stress weight) of mode i."""
    q = [f"q{i}" for i in range(m)]
    v = [f"v{i}" for i in range(m)]
    held = ", ".join(f"a{i}, b{i}, s{i}" for i in range(m))
    lines = [
        "def make(C, Ssub, sqrt, absolute):",
        "    (" + ", ".join(f"E00_{i}, E01_{i}, E10_{i}, E11_{i}, W_{i}, S_{i}"
                            for i in range(m)) + ",) = C",
        "    def step(sim):",
        "        z = sim.z",
        "        view = sim._zview",
        "        if view is None or view.obj is not z:",
        "            view = sim._zview = memoryview(z)",
        f"        {', '.join(q + v)}, *f = view.tolist()",
        "        held = sim._held",
        "        if held is None or held[0] != f:",
        "            held = sim._held = sim._held_force(f)",
        f"        _, {held}, bound = held",
    ]
    for i in range(m):
        lines += [f"        x, y = q{i} - s{i}, v{i} * W_{i}",
                  f"        bound += S_{i} * sqrt(x * x + y * y)"]
    lines.append("        peak = float(absolute(Ssub @ z).max()) "
                 "if bound > sim.peak_stress_ratio else 0.0")
    for i in range(m):
        lines += [f"        view[{i}] = E00_{i} * q{i} + E01_{i} * v{i} + a{i}",
                  f"        view[{m + i}] = E10_{i} * q{i} + E11_{i} * v{i} + b{i}"]
    lines += ["        return peak", "    return step", "",
              # one actuator's held force: held_force's arithmetic, unrolled
              "def make_held(B, G, W2, per_newton):",
              "    (" + ", ".join(f"B_{i}, G0_{i}, G1_{i}, W2_{i}" for i in range(m)) +
              ",) = [c for i in range(len(B)) for c in (B[i], *G[i], W2[i])]",
              "    def held(f):",
              "        f0 = f[0]",
              "        " + "; ".join(f"u{i} = B_{i} * f0" for i in range(m)),
              "        return (f, " + ", ".join(
                  f"G0_{i} * u{i}, G1_{i} * u{i}, u{i} / W2_{i}" for i in range(m)) +
              ", abs(f0) * per_newton)",
              "    return held"]
    return "\n".join(lines) + "\n"


def scalar_stepper(E, G, winv, weight, Ssub, one_actuator=None):
    """The step of a prepared step length: ``step(sim) -> peak`` of the stress at the
    checked instants (0.0 when the bound says that they cannot pass the peak so far).

    E (2, 2, m), G (2, m): each mode's transition and force gain (:func:`.zoh.
    oscillator_zoh`); winv, weight (m,): 1 / w and the stress weights; Ssub: the stacked
    stress maps of the instants. The simulator holds ``_zview`` and ``_held`` (the held
    force's :func:`held_force`). ``one_actuator``: (modal input per newton (m,), w^2 (m,),
    the static stress per newton) of a model of one actuator, whose held force the step's
    ``held(f)`` then gives, unrolled."""
    m = len(winv)
    src = _SOURCE.get(m)
    if src is None:
        src = _SOURCE[m] = _source(m)
    space: dict = {}
    exec(compile(src, f"<flexgripper scalar step, {m} modes>", "exec"), space)
    consts = []
    for i in range(m):
        consts += [float(E[0, 0, i]), float(E[0, 1, i]), float(E[1, 0, i]), float(E[1, 1, i]),
                   float(winv[i]), float(weight[i])]
    step = space["make"](tuple(consts), Ssub, math.sqrt, np.abs)
    step.gains = [(float(G[0, i]), float(G[1, i])) for i in range(m)]
    step.held = None
    if one_actuator is not None:
        b, w2, per_newton = one_actuator
        step.held = space["make_held"](b, step.gains, w2, per_newton)
    return step


def held_force(f: list, gains, modal_input, w2, stress_static, per_newton) -> tuple:
    """What the step needs of a held force f [N]: (f, per mode its share of the step, g0 u
    and g1 u, and its static modal state u / w^2, then the static state's peak stress).
    For one actuator that peak is |f| times the largest static stress per newton: no array
    work."""
    if len(f) == 1:
        u = [b[0] * f[0] for b in modal_input]
        static = abs(f[0]) * per_newton
    else:
        fa = np.asarray(f)
        u = (np.asarray(modal_input) @ fa).tolist()
        static = float(np.abs(stress_static @ fa).max())
    out = [f]
    for (g0, g1), ui, w2i in zip(gains, u, w2):
        out += (g0 * ui, g1 * ui, ui / w2i)
    out.append(static)
    return tuple(out)
