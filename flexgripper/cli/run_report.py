"""The report of a closed-loop ``flexgripper run``: the figures of each step, between and at
the samples, the noise-limited resolution at rest, and their text."""

from __future__ import annotations

import math

import numpy as np

from ..analysis.metrics import step_metrics
from .analyze import _g, _pct            # (a figure or --; a percentage in its column)

__all__ = ["closed_loop_report", "print_closed_loop", "real_time_factor", "print_logs"]


def closed_loop_report(runs, fines, setpoints, duration, params, cparams) -> dict:
    out = {"mode": "closed_loop", "duration": duration, "setpoints": setpoints,
           "control_rate": cparams["control_rate"], "publish_rate": params["publish_rate"]}
    for label, s in runs.items():
        a = s.log.arrays()
        c = s.controller
        fine = fines[label]
        steps = []
        prev = cparams["initial_setpoint"]
        for i, (t, v) in enumerate(setpoints):
            if c.refusal(float(v)) is not None:
                steps.append({"time": t, "from": prev, "to": v, "refused": True})
                continue
            start, stop = s.log.keep[i]                # the window, as between samples
            i0, i1 = np.searchsorted(a["t"], [start, stop + 1e-12])
            ms = step_metrics(a["t"][i0:i1], a["y"][i0:i1], t, v, start=prev,
                              end_time=stop)
            tf_, yf = fine.windows[i]
            mf = step_metrics(tf_, yf, t, v, start=prev)
            peak = s.log.segment_peak[i]
            steps.append({"time": t, "from": prev, "to": v, "refused": False,
                          "sampled": ms.as_dict(), "continuous": mf.as_dict(),
                          "peak_force": peak[c.actuator] if peak else math.nan})
            prev = v
        rep = c.design.report
        out[label] = {
            "resolution": rest_noise(a, s.log.keep, setpoints, c),
            "estimator": dict(c.estimator_report, kind=c.params["estimator"]),
            "design": c.design.kind,
            "predicted": {k: rep.get(k) for k in
                          ("gain_margin_db", "phase_margin_deg", "gain_crossover_hz",
                           "stability_margin", "closed_loop_bandwidth_hz",
                           "nominal_spectral_radius", "worst_spectral_radius",
                           "predicted_overshoot_percent", "predicted_settling_time",
                           "loop_delay", "tolerated_delay", "control_period")},
            "steps": steps,
            "peak_force": max(s.log.peak_force) if s.log.peak_force else math.nan,
            "peak_stress_ratio": float(s.device.sim.peak_stress_ratio),
            "peak_stress_ratio_continuous": fine.peak_stress_ratio,
            "yielded": bool(s.device.sim.yielded),
            "saturation_events": c.saturations,
            "refused_setpoints": c.refused,
            "real_time_factor": real_time_factor(duration, s.wall_time),
            "bag": str(s.bag_path) if s.bag_path else None,
            "messages": dict(s.bus.published),
            "logs": [list(x) for x in s.log.logs],
        }
    model = next(iter(runs.values())).model
    f1 = _first_driven_mode(model)
    out["first_mode_hz"] = f1
    out["first_mode_period"] = 1.0 / f1
    out["mechanism"] = model.spec.name
    out["command_unit"] = model.units[0]
    return out


def _first_driven_mode(model) -> float:
    """The lowest mode that carries 0.1 % of the static gain to point C [Hz] (with a stiff
    stack the lowest mode may be an antisymmetric one the actuator cannot drive)."""
    from ..mechanism import modal_table

    for row in modal_table(model, count=min(20, model.ndof)):
        if abs(row.participation) >= 1e-3:
            return float(row.frequency)
    return float(model.frequencies[0])


def rest_noise(a, windows, setpoints, controller) -> dict:
    """The noise-limited positioning resolution: over the second half of each accepted
    step's window (at rest), the RMS of point C about its mean there (pooled over the
    steps), of its error from the setpoint, and of what the sensor read about its mean."""
    dev, err, meas = [], [], []
    for (t0, t1), (_, v) in zip(windows, setpoints):
        if controller.refusal(float(v)) is not None:
            continue
        mid = 0.5 * (t0 + t1)
        y = a["y"][(a["t"] >= mid) & (a["t"] <= t1)]
        ym = a["ym"][(a["tm"] >= mid) & (a["tm"] <= t1)]
        if y.size > 1:
            dev.append(y - y.mean())
            err.append(y - v)
        if ym.size > 1:
            meas.append(ym - ym.mean())

    def rms(parts):
        return float(np.sqrt(np.mean(np.concatenate(parts) ** 2))) if parts else math.nan

    return {"rms_about_mean": rms(dev), "rms_error": rms(err), "measured_rms": rms(meas),
            "samples": int(sum(p.size for p in dev))}


def _fmt_ms(v):
    return "   --   " if v is None else f"{v * 1e3:7.2f} "


def _robust(p) -> str:
    worst = p["worst_spectral_radius"]
    if worst is None or not math.isfinite(worst):
        return "not checked over the uncertainty set"
    delay, tolerated = p.get("loop_delay") or 0.0, p.get("tolerated_delay")
    within = f" and delays up to {delay * 1e3:g} ms" if delay > 0 else ""
    out = (f"{'stable' if worst < 1 else 'NOT stable'} over the uncertainty set{within} "
           f"(worst spectral radius {worst:.3f})")
    if tolerated is None:
        return out
    if tolerated > 0:
        return out + f", and with up to {tolerated * 1e3:g} ms of delay"
    from ..control.delays import DELAY_SCAN

    first = DELAY_SCAN[0] * (p.get("control_period") or math.nan)
    return out + (f"; {first * 1e3:g} ms of delay between a sample and its command makes it "
                  f"unstable (--loop-delay designs for one)")


def print_closed_loop(r) -> None:
    d = r["designed"]
    p = d["predicted"]
    unit = r.get("command_unit", "N")
    what = "voltage" if unit == "V" else "force"
    print(f"{r['mechanism']}: closed loop at {r['control_rate']:g} Hz (device publishing at "
          f"{r['publish_rate']:g} Hz); first mode {r['first_mode_hz']:.1f} Hz, period "
          f"{r['first_mode_period'] * 1e3:.3f} ms; control period "
          f"{1e3 / r['control_rate']:.3f} ms")
    origin = ("designed from the identified transfer function" if d["design"] != "pid" else
              "design: pid, from the controller parameters")
    print(f"controller ({origin}): predicted gain "
          f"margin {_g(p['gain_margin_db'], fmt='{:.1f}')} dB, phase margin "
          f"{_g(p['phase_margin_deg'], fmt='{:.1f}')} deg, closed-loop bandwidth "
          f"{_g(p['closed_loop_bandwidth_hz'], fmt='{:.1f}')} Hz, nominal settling "
          f"{_g(p['predicted_settling_time'], 1e3, '{:.1f}')} ms; {_robust(p)}")
    for label in ("designed", "pid"):
        if label not in r:
            continue
        x = r[label]
        title = ("designed controller" if label == "designed" else
                 "plain PID (same TF, no shaping or feedforward)")
        print(f"\n{title}: {x['real_time_factor']:.1f} x real time")
        print(f"  {'step [um]':>14s} | {'published samples':^44s} | "
              f"{'between samples (re-simulated)':^30s}")
        print(f"  {'':14s} | {'rise ms':>8s} {'overshoot':>9s} {'settle ms':>9s} "
              f"{'ss error':>9s} {('F max N' if unit == 'N' else 'V max'):>7s} | "
              f"{'overshoot':>9s} {'settle ms':>9s}")
        for s in x["steps"]:
            head = f"{_um(s['from']):>6s} -> {_um(s['to']):>5s}"
            if s["refused"]:
                print(f"  {head:>14s} | refused by the controller ({what} or yield limit)")
                continue
            m, c = s["sampled"], s["continuous"]
            print(f"  {head:>14s} | {_fmt_ms(m['rise_time'])} {_pct(m['overshoot'], 8, 2)} "
                  f"{_fmt_ms(m['settling_time'])} {_pct(m['steady_state_error'], 8, 4)} "
                  f"{s['peak_force']:7.4f} | {_pct(c['overshoot'], 8, 2)} "
                  f"{_fmt_ms(c['settling_time'])}")
        res, est = x["resolution"], x["estimator"]
        tail = (", closed on as it is" if est["kind"] == "none" else
                f"; Kalman estimator: predicted {est['estimate_rms'] * 1e9:.2f} nm of "
                f"{est['measurement_rms'] * 1e9:.2f} nm, worst spectral radius "
                f"{est['worst_spectral_radius']:.3f} over the uncertainty set")
        print(f"  at rest ({res['samples']} samples, the second half of each hold): point C "
              f"{res['rms_about_mean'] * 1e9:.2f} nm RMS about its mean (the resolution), "
              f"{res['rms_error'] * 1e9:.2f} nm RMS from the setpoint; the sensor reads "
              f"{res['measured_rms'] * 1e9:.2f} nm RMS" + tail)
        print(f"  peak {what} {x['peak_force']:.4f} {unit}, peak stress ratio "
              f"{x['peak_stress_ratio_continuous']:.3f} of yield"
              + (" (past yield!)" if x["yielded"] else "")
              + f", saturated {x['saturation_events']} times, refused setpoints "
                f"{x['refused_setpoints']}")
        print_logs(x["logs"])
    if d["bag"]:
        print(f"\nrecorded {sum(d['messages'].values())} messages to {d['bag']}")
    if r.get("plot"):
        print(f"wrote {r['plot']}" + (f" and {r['sensor_plot']}" if r.get("sensor_plot")
                                      else ""))


def _um(x: float) -> str:
    """A setpoint [m] in um for the table: one decimal, or its significant digits when
    smaller than that shows."""
    v = x * 1e6
    return f"{v:.1f}" if v == 0 or abs(v) >= 0.05 else f"{v:.2g}"


def real_time_factor(duration, wall_time) -> float:
    """Simulated time over the wall time it took (inf when too fast to measure)."""
    return duration / wall_time if wall_time > 0 else math.inf


def print_logs(logs) -> None:
    """The nodes' log messages of a run, one a line with their simulated time [s]."""
    for t, node, level, text in logs:
        print(f"  [{t:.4f} s] {node} {level}: {text}")
