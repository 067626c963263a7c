"""The plots of ``flexgripper run``: the closed loop's steps (and, for a long run, the whole
run from its fixed-size pictures) and the open-loop step response."""

from __future__ import annotations

import numpy as np

__all__ = ["plot_closed_loop", "plot_open_loop", "plot_grasp", "plot_measured"]

COLORS = {"designed": "#08519c", "pid": "#cb181d"}
NAMES = {"designed": "designed", "pid": "plain PID"}


def plot_closed_loop(path, runs, report, fines) -> None:
    """The steps (time in ms) and, for a run much longer than its setpoint changes, the
    whole run below them (time in s) from the fixed-size pictures."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    view = min(report["duration"], report["setpoints"][-1][0] + 0.05)
    long = report["duration"] > 1.5 * view
    fig, axes = plt.subplots(3 if long else 2, 1, figsize=(8, 8.5 if long else 6),
                             gridspec_kw={"height_ratios": [3, 1.3] + ([2] if long else [])})
    for label, s in runs.items():
        if long:
            _kept(axes[0], axes[1], label, s.log.arrays(), fines[label].windows, view)
        else:
            _pictured(axes[0], axes[1], label, s, fines[label].picture)
    sp = np.array(report["setpoints"])
    tt = np.r_[0.0, sp[:, 0], report["duration"]]
    vv = np.r_[0.0, sp[:, 1], sp[-1, 1]]
    axes[0].step(tt * 1e3, vv * 1e6, where="post", color="k", lw=0.9, ls="--",
                 label="setpoint")
    d = report["designed"]["predicted"]
    axes[0].set_title(f"{report['mechanism']}: closed loop at {report['control_rate']:g} Hz "
                      f"(first mode {report['first_mode_hz']:.0f} Hz); designed controller: "
                      f"GM {d['gain_margin_db']:.1f} dB, PM {d['phase_margin_deg']:.0f} deg",
                      fontsize=9)
    top = 1.6 * max(abs(v) for v in vv) * 1e6
    axes[0].set_ylim(-0.2 * top, top)
    axes[0].set_ylabel("point C displacement [um]")
    axes[1].set_ylabel("force [N]")
    axes[1].set_xlabel("time [ms]")
    for ax in axes[:2]:
        ax.set_xlim(0.0, view * 1e3)
    if long:
        _overview(axes[2], runs, fines, tt, vv, top)
    for ax in axes:
        ax.legend(fontsize=7, loc="upper right", ncol=2)
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)


def _pictured(ax_y, ax_f, label, s, pic) -> None:
    """A short run: everything, from the pictures (one bin per sample)."""
    name, color = NAMES[label], COLORS[label]
    ax_y.fill_between(pic["t"] * 1e3, pic["lo"] * 1e6, pic["hi"] * 1e6, color=color, lw=0.6,
                      alpha=0.5, step="post", label=f"{name}: point C (between samples)")
    _samples(ax_y, s.log.y_picture, 1e6, ".", color=color, ms=2.5,
             label=f"{name}: point_c as published")
    _samples(ax_f, s.log.force_picture, 1.0, "-", color=color, lw=0.9, label=name,
             drawstyle="steps-post")


def _kept(ax_y, ax_f, label, a, windows, view) -> None:
    """A long run's steps: the samples kept in the step windows, up to ``view`` [s]."""
    name, color = NAMES[label], COLORS[label]
    for i, (t, y) in enumerate(windows):
        w = t <= view
        ax_y.plot(t[w] * 1e3, y[w] * 1e6, "-", color=color, lw=0.8, alpha=0.7,
                  label=f"{name}: point C (between samples)" if i == 0 else None)
    w = a["t"] <= view
    ax_y.plot(a["t"][w] * 1e3, a["y"][w] * 1e6, ".", color=color, ms=2.5,
              label=f"{name}: point_c as published")
    w = a["cmd_t"] <= view
    ax_f.step(a["cmd_t"][w] * 1e3, a["cmd"][w, 0], where="post", color=color, lw=0.9,
              label=name)


def _overview(ax, runs, fines, tt, vv, top) -> None:
    """The whole run, time in s: each picture bin's min to max between the samples."""
    for label in reversed(list(runs)):        # the designed controller's on top
        pic = fines[label].picture
        ax.fill_between(pic["t"], pic["lo"] * 1e6, pic["hi"] * 1e6, step="post",
                        color=COLORS[label], alpha=0.5, lw=0.6,
                        label=f"{NAMES[label]}: point C, min to max per "
                              f"{tt[-1] / max(1, pic['t'].size):.2g} s")
    ax.step(tt, vv * 1e6, where="post", color="k", lw=0.9, ls="--", label="setpoint")
    ax.set_xlim(0.0, tt[-1])
    lo, hi = ax.get_ylim()
    ax.set_ylim(max(lo, -2 * top), min(hi, 3 * top))
    ax.set_ylabel("point C [um]")
    ax.set_xlabel("time [s] (the whole run)")


def _samples(ax, envelope, scale, style, **kw) -> None:
    """A signal from its fixed-size picture: the samples themselves while each bin holds
    one, else the band of each bin's min to max (a long run)."""
    p = envelope.arrays()
    if envelope.width == 1:
        ax.plot(p["t"] * 1e3, p["mean"] * scale, style, **kw)
        return
    kw.pop("drawstyle", None)
    kw.pop("ms", None)
    ax.fill_between(p["t"] * 1e3, p["min"] * scale, p["max"] * scale, step="post",
                    alpha=0.6, **kw)


def plot_open_loop(path, log, target, step_time, title, name):
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(7, 5),
                                 gridspec_kw={"height_ratios": [3, 1]})
    _samples(a1, log.y_picture, 1e6, "-", lw=1.0, label=f"point {name} (point_c)")
    a1.axhline(target * 1e6, color="k", ls="--", lw=0.8, label="static solution")
    a1.set_ylabel(f"{name} displacement [um]")
    a1.legend(loc="lower right", fontsize=8)
    a1.grid(True, lw=0.3)
    a1.set_title(f"{title}: open-loop force step at {step_time * 1e3:g} ms", fontsize=9)
    _samples(a2, log.force_picture, 1.0, "-", color="#cb181d", lw=1.0,
             drawstyle="steps-post")
    a2.set_xlim(a1.get_xlim())
    a2.set_ylabel("force [N]")
    a2.set_xlabel("time [ms]")
    a2.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=140)
    plt.close(fig)


def plot_grasp(path, results) -> None:
    """Per object: the true grip force, the controller's estimate and its reference (top),
    the gap between the jaws and the object's height (bottom), time in ms."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(results), figsize=(5.5 * len(results), 6.5),
                             squeeze=False, sharex="col",
                             gridspec_kw={"height_ratios": [3, 1.6]})
    for col, (r, tr) in enumerate(results):
        t = 1e3 * np.asarray(tr.t)
        unit, scale = ("mN", 1e3) if r["grip_force"] >= 1e-4 else ("uN", 1e6)
        ax = axes[0, col]
        ax.plot(t, scale * np.asarray(tr.force), color="#08519c", lw=1.6,
                label="grip force (device, true)")
        ax.plot(t, scale * np.asarray(tr.estimate), color="#f16913", lw=1.0, ls="--",
                label="estimate (controller, no force sensor)")
        ref = np.asarray(tr.reference)
        ax.plot(t[ref > 0], scale * ref[ref > 0], color="#636363", lw=0.8, ls=":",
                label="force reference")
        ax.set_ylim(-0.1 * scale * r["grip_force"], 1.6 * scale * r["grip_force"])
        ax.set_ylabel(f"force [{unit}]")
        ax.set_title(f"{r['object']}: grip {scale * r['grip_force']:.3g} {unit}, overshoot "
                     f"{100 * r['overshoot']:.1f} %, settling {1e3 * r['settling']:.0f} ms")
        ax.legend(loc="upper left", fontsize=8)
        ax.grid(alpha=0.3)
        ax2 = axes[1, col]
        ax2.plot(t, 1e6 * np.asarray(tr.gap), color="#31a354", label="jaw gap")
        ax2.set_ylabel("gap [um]")
        ax2.set_xlabel("time [ms]")
        ax2.grid(alpha=0.3)
        ax3 = ax2.twinx()
        y = np.asarray(tr.object_y)
        ax3.plot(t, 1e9 * (y - np.nanmin(y)) if np.isfinite(y).any() else y,
                 color="#756bb1", lw=0.8, label="object y (pull)")
        ax3.set_ylabel("object y [nm]")
        ax2.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_measured(path, run, report) -> None:
    """What the sensor read against the truth, for the designed controller's run: the first
    step (um, top) and the hold after it (nm from the setpoint, bottom), with the
    resolution at rest and the sensor's own RMS."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    a = run.log.arrays()
    (t0, v), t1 = report["setpoints"][0], run.log.keep[0][1]
    res = report["designed"]["resolution"]
    fig, (top, low) = plt.subplots(2, 1, figsize=(8, 6.5),
                                   gridspec_kw={"height_ratios": [1.4, 2]})
    for ax, (lo, hi), scale, sub in ((top, (t0 - 0.002, t0 + 0.02), 1e6, 0.0),
                                     (low, (t0 + 0.02, t1), 1e9, v)):
        w, wm = (a["t"] >= lo) & (a["t"] <= hi), (a["tm"] >= lo) & (a["tm"] <= hi)
        ax.plot(a["tm"][wm] * 1e3, (a["ym"][wm] - sub) * scale, ".", color="#f16913",
                ms=3.5, label="point_c_measured (the sensor: what the loop is closed on)")
        ax.plot(a["t"][w] * 1e3, (a["y"][w] - sub) * scale, ".-", color="#08519c", ms=3,
                lw=0.8, label="point_c (the truth)")
        ax.set_xlim(lo * 1e3, hi * 1e3)
        ax.grid(True, lw=0.3)
        ax.legend(fontsize=7, loc="lower right" if ax is top else "upper right")
    top.set_ylabel("point C [um]")
    top.set_title(f"{report['mechanism']}: the {v * 1e6:g} um step as the sensor reads it "
                  f"and as it is", fontsize=9)
    low.set_ylabel("from the setpoint [nm]")
    low.set_xlabel("time [ms]")
    est = "Kalman filter on" if report["designed"]["estimator"]["kind"] == "kalman" else \
        "closed on the measurement"
    low.set_title(f"at rest: point C {res['rms_about_mean'] * 1e9:.2f} nm RMS about its mean "
                  f"(the resolution, {est}), the sensor {res['measured_rms'] * 1e9:.1f} nm "
                  f"RMS", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
