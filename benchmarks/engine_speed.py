#!/usr/bin/env python3
"""Speed and accuracy of the dynamics engine on config/gripper.yaml, against scipy.

Prints, for the reduced model (modes below 20 kHz, static correction) and the full model:
- the cost of one step and the real-time factor of a single simulator stepped one call at
  a time (what the ROS node does) at dt = 10 us and dt = 1 ms;
- the same for the batch API (``Simulator.run``: each mode as an IIR filter in C), which is
  what offline runs use;
- what a user would otherwise write: scipy.integrate.solve_ivp (Radau, rtol 1e-8) on the
  same M, B, K for a force step, the speed ratio and the largest difference between the two
  trajectories;
- what the reduction costs: reduced vs full step response and frequency response.
Medians over --repeat runs; the machines are shared and noisy.

    python benchmarks/engine_speed.py [--repeat 5] [--ivp-duration 1e-3]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from flexgripper.dynamics import Engine  # noqa: E402
from flexgripper.mechanism import load_model  # noqa: E402
from flexgripper.paths import config_path  # noqa: E402


def median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def per_step(engine, dt, steps, repeat):
    sim = engine.new()
    sim.set_force([0.05])
    sim.step(dt)                                   # discretise once, as the node does

    def go():
        for _ in range(steps):
            sim.step(dt)
    return median_time(go, repeat) / steps


def batch(engine, dt, steps, repeat):
    sim = engine.new()
    F = np.full((steps, 1), 0.05)
    sim.run(F[:10], dt)                            # imports and first call out of the way
    return median_time(lambda: engine.new().run(F, dt), repeat) / steps


def closed_loop_step(engine, repeat, dt=1e-3, steps=20000):
    """What the device does every period in closed loop: a new force, then one step; the
    scalar path (small models) against the matrix path it replaces, in the same run."""
    from flexgripper.dynamics import simulator as engine_module

    forces = np.random.default_rng(0).uniform(0.0, 0.05, steps).tolist()

    def cost(scalar_modes):
        saved = engine_module.SCALAR_MODES
        engine_module.SCALAR_MODES = scalar_modes
        try:
            sim = engine.new()
            sim.set_force([0.05])
            sim.step(dt)
            sim.step(dt)                           # the transition cached
        finally:
            engine_module.SCALAR_MODES = saved

        def held():
            for _ in range(steps):
                sim.step(dt)

        def changing():
            for f in forces:
                sim.set_force(np.array([f]) if scalar_modes == 0 else [f])
                sim.step(dt)
        return (median_time(held, repeat) / steps, median_time(changing, repeat) / steps,
                sim.peak_stress_ratio)

    (h0, c0, p0), (h1, c1, p1) = cost(0), cost(engine_module.SCALAR_MODES)
    print(f"\nreduced, dt {dt:g} s, one call per step (what the node does):")
    print(f"  step, force held:           {1e6 * h1:6.2f} us (matrix path {1e6 * h0:6.2f} us, "
          f"{h0 / h1:4.1f} x)")
    print(f"  set_force + step, new force: {1e6 * c1:6.2f} us (matrix path {1e6 * c0:6.2f} us, "
          f"{c0 / c1:4.1f} x)")
    print(f"  peak stress ratio over the same forces: {p1:.15g} vs {p0:.15g}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--ivp-duration", type=float, default=1e-3,
                    help="length of the solve_ivp comparison [s] (Radau at rtol 1e-8 needs "
                         "~25 s per ms here)")
    args = ap.parse_args(argv)
    model = load_model(config_path("gripper.yaml"))
    reduced, full = Engine.build(model), Engine.build(model, full=True)
    print(f"{model.spec.name}: {model.ndof} dofs; reduced model {reduced.size} modes "
          f"(<= {model.frequencies[reduced.size - 1]:.0f} Hz) + static correction, full "
          f"{full.size} modes (up to {model.frequencies[-1]:.3g} Hz)\n")
    print(f"{'model':8s} {'dt':>7s} {'API':>6s} {'us/step':>9s} {'steps/s':>11s} {'real-time x':>12s}")
    for name, eng in (("reduced", reduced), ("full", full)):
        for dt in (1e-5, 1e-3):
            for api, fn, n in (("step", per_step, 20000), ("batch", batch, 200000)):
                c = fn(eng, dt, n, args.repeat)
                print(f"{name:8s} {dt:7.0e} {api:>6s} {1e6 * c:9.3f} {1 / c:11.3e} {dt / c:12.1f}")

    closed_loop_step(reduced, args.repeat)

    # what a user would otherwise write
    from scipy.integrate import solve_ivp

    n = model.ndof
    Minv = np.linalg.inv(model.M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Minv @ model.K, -Minv @ model.B]])
    f = 0.05
    b = np.concatenate([np.zeros(n), Minv @ model.input_matrix[:, 0] * f])
    T, dt = args.ivp_duration, 1e-5
    steps = int(round(T / dt))
    t_eval = dt * np.arange(steps + 1)
    scale = np.concatenate([np.full(n, 1e-6), np.full(n, 1e-2)])
    t0 = time.perf_counter()
    ivp = solve_ivp(lambda t, x: A @ x + b, (0, T), np.zeros(2 * n), method="Radau",
                    rtol=1e-8, atol=1e-8 * scale, jac=A, t_eval=t_eval)
    t_ivp = time.perf_counter() - t0
    c = model.controlled
    y_ivp = c @ ivp.y[:n]
    print(f"\nforce step {f} N, {T * 1e3:g} ms sampled every {dt * 1e6:g} us, point C:")
    print(f"  scipy solve_ivp Radau rtol 1e-8, full M, B, K: {t_ivp:8.3f} s "
          f"({ivp.nfev} evaluations)")
    for name, eng in (("full", full), ("reduced", reduced)):
        F = np.full((steps, 1), f)
        tr = eng.new().run(F, dt)
        t_ours = median_time(lambda: eng.new().run(F, dt), args.repeat)
        t_step = per_step(eng, dt, steps, 1) * steps
        diff = np.abs(tr.outputs[0] - y_ivp).max() / np.abs(y_ivp).max()
        print(f"  flexgripper {name:7s}: batch {t_ours * 1e3:8.3f} ms ({t_ivp / t_ours:9.0f} x "
              f"faster), step by step {t_step * 1e3:8.3f} ms ({t_ivp / t_step:7.0f} x); "
              f"largest difference {diff:.2e} of the peak")

    # what the reduction costs
    F = np.full((20000, 1), f)
    yr = reduced.new().run(F, 1e-5).outputs[0]
    yf = full.new().run(F, 1e-5).outputs[0]
    print(f"\nreduction ({reduced.size} of {full.size} modes): step response over 200 ms, "
          f"largest difference {np.abs(yr - yf).max() / np.abs(yf).max():.2e} of the peak; "
          f"DC gain equal to {abs(reduced.static_outputs([1.0])[reduced.controlled_index] / full.static_outputs([1.0])[full.controlled_index] - 1):.1e}")
    w = 2 * np.pi * np.array([100.0, 900.0, 2e3, 5e3, 10e3, 20e3])
    print("  frequency response |G_reduced / G_full - 1|:", end="")
    for wi in w:
        Gr = _frf(reduced, wi)
        Gf = _frf(full, wi)
        print(f"  {wi / 2 / np.pi:g} Hz {abs(Gr / Gf - 1):.1e}", end="")
    print()


def _frf(eng, w):
    """Continuous frequency response force -> controlled output of an engine's model."""
    c = eng.model.controlled
    modal = (c @ eng.Phi) * eng.modal_input[:, 0] / (eng.omega ** 2 - w * w
                                                    + 2j * eng.zeta * eng.omega * w)
    return modal.sum() + c @ eng.residual[:, 0]


if __name__ == "__main__":
    main()
