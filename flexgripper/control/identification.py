"""Identification: (force, point C) time series -> continuous-time transfer function [SI].

Data (:class:`ExperimentData`) are on a uniform grid t_k = t_0 + k dt: ``u[k]`` is the force
held over [t_k, t_k + dt) (zero-order hold) and ``y[k]`` the controlled output (point C
along its axis, from rest) sampled at t_k, just before ``u[k]`` acts -- the convention of
:meth:`flexgripper.dynamics.Simulator.run`. NaN in ``y`` marks a missing sample; it is left
out of fitting and scoring while the force, known throughout, keeps the model's state right.
They come from a simulated experiment (:func:`run_experiment`) or a recording
(:func:`load_recording`).

Method (:func:`identify`), in three steps:

1. Markov parameters (the sampled impulse response) by linear least squares on the
   estimation data, and discrete realizations from them by the eigensystem realization
   algorithm (python-control's ``eigensys_realization``): of the requested order, and of a
   few higher orders cut back to it by keeping the poles that carry most of the output
   (noise in poorly excited directions of the Markov estimate makes spurious poles; the
   data reject them). The best fitting of these starts are refined. All of this is linear,
   has no local minima and is consistent under sensor noise (the regressors are the known
   forces). ``control.markov`` solves the same least squares with a dense
   N x m Toeplitz matrix, O(N m^2) time and N m memory: for 14 000 samples and m = 1000
   (a mode with damping ratio 0.01 at 10 kHz needs m ~ 500..1000) 2.1 s and 112 MB, for a
   100 kHz record (140 000 samples, m = 2000) 2.2 GB. We form its normal equations from
   FFT correlations minus the terms past the end of the record instead, O(N log N + m^3):
   0.25 s for the first case, the same answer to round-off (a test).
2. The discrete poles z are carried to continuous time, s = log(z) / dt. A sampled mode is
   known only modulo the sampling frequency (a 902.6 Hz mode sampled at 1 kHz rings exactly
   like one at 97.4 Hz, 1097.4 Hz, ...; the fit is the same on every branch): without
   ``frequency_hint`` the principal branch (below the Nyquist frequency) is taken; with it,
   the branch nearest each hint. The decay rate zeta w, the DC gain and the sampled
   response are identified whatever the branch; which branch, only prior knowledge says.
3. Output-error refinement: the continuous model is written as a sum of second-order
   modes w^2 (g + h s / w) / (s^2 + 2 zeta w s + w^2) (and first-order ones, and an
   optional feedthrough), simulated exactly with the zero-order hold (the engine's
   ``oscillator_zoh``), and the simulation error on the estimation data is minimised by
   ``scipy.optimize.least_squares`` over (ln w, ln zeta) of each mode, the gains solved
   linearly inside (variable projection). For white sensor noise this is the maximum-
   likelihood (prediction-error) estimate; parameterised in continuous time it needs no
   d2c, keeps every mode stable and handles modes above the Nyquist frequency.

The fit is the NRMSE [%] = 100 (1 - ||y - y_model|| / ||y - mean(y)||) on data not used for
fitting: the last ``validation`` fraction of the record (the model is simulated from the
start of the record, so its state at the split is right) or a second experiment.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError, Problems
from ..mechanism.description import AXES
from ..validate import number, read_yaml

__all__ = ["ExperimentData", "run_experiment", "load_recording", "identify",
           "IdentificationResult", "Pole", "Fit", "Comparison", "ComparisonRow",
           "compare_with_model",
           "save_identified", "load_identified", "nrmse", "markov_parameters",
           "model_frequency_response", "FORMAT"]

FORMAT = "flexgripper/identified_tf"
MARKOV_LENGTH = 500        # Markov parameters of the ERA start: first pass
MARKOV_LENGTH_MAX = 2000   # and at most, for slowly decaying modes (cost ~ m^3)
VERSION = 1
_AXIS_UNIT = {"x": "m", "y": "m", "theta": "rad"}


def _sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


# ============================================================================================
# data


@dataclass(frozen=True)
class ExperimentData:
    """One experiment on a uniform grid (see the module docstring for the convention).

    t (N,) [s]; u (N,) force held over [t_k, t_k + dt) [N]; y (N,) controlled output at
    t_k, before u[k] acts, from rest [m or rad]; NaN = missing. ``rest_force`` [N]: the
    force the device was at rest under before t_0 (0 for an experiment from rest); the
    identification works with u - rest_force. ``provenance``: where the data came from
    (mechanism and the SHA-256 of its file, experiment and its parameters, recording...).
    """

    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    dt: float
    rest_force: float = 0.0
    input_name: str = "force"
    output_name: str = "C.x"
    output_unit: str = "m"
    provenance: dict = field(default_factory=dict)

    def __post_init__(self):
        p = Problems("data")
        t, u, y = (np.array(v, dtype=float).reshape(-1) for v in (self.t, self.u, self.y))
        if not (t.size == u.size == y.size):
            p.add("", f"t, u and y must have the same length, got {t.size}, {u.size}, {y.size}")
        if not (isinstance(self.dt, (int, float, np.floating)) and math.isfinite(self.dt)
                and self.dt > 0):
            p.add("dt", f"must be a finite sampling period > 0 [s], got {self.dt!r}")
        if not np.all(np.isfinite(u)):
            p.add("u", f"must be finite (sample {int(np.argmax(~np.isfinite(u)))} is not)")
        if not np.all(np.isfinite(t)):
            p.add("t", "must be finite")
        if np.any(np.isinf(y)):
            p.add("y", "must be finite or NaN (missing)")
        if not math.isfinite(float(self.rest_force)):
            p.add("rest_force", "must be finite")
        if u.size < 2:
            p.add("u", f"needs at least 2 samples, got {u.size}")
        p.raise_if_any()
        for name, v in (("t", t), ("u", u), ("y", y)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)
        object.__setattr__(self, "dt", float(self.dt))
        object.__setattr__(self, "rest_force", float(self.rest_force))

    @property
    def n(self) -> int:
        return int(self.u.size)

    @property
    def missing(self) -> int:
        """How many samples of y are missing (NaN)."""
        return int(np.count_nonzero(np.isnan(self.y)))

    def with_noise(self, std: float, seed: int = 0) -> "ExperimentData":
        """The same data with N(0, std^2) sensor noise [m] added to y (seeded)."""
        s = float(std)
        if not (math.isfinite(s) and s >= 0):
            raise InputError([f"noise: must be a finite standard deviation >= 0 [m], got {std!r}"])
        if s == 0:
            return self
        rng = np.random.default_rng(seed)
        prov = dict(self.provenance)
        prov["noise"] = {"std": s, "seed": int(seed), "distribution": "normal, white"}
        return replace(self, y=self.y + rng.normal(0.0, s, self.n), provenance=prov)


_KINDS = ("step", "chirp", "prbs")


def _default_duration(kind: str, dt: float) -> float:
    # 2 s (20 000 samples at 10 kHz), at least 20 000 samples; a step only needs its
    # ringing (time constant 1/(zeta w) = 18 ms for the gripper) to die out
    if kind == "step":
        return max(0.25, 2000 * dt)
    return max(2.0, 20000 * dt)


def run_experiment(model, kind: str = "prbs", *, dt: float = 1e-4, duration: float | None = None,
                   offset: float | None = None, amplitude: float | None = None,
                   fraction: float = 0.5, noise: float = 0.0, seed: int = 0, actuator: int = 0,
                   f0: float | None = None, f1: float | None = None, method: str = "log",
                   clock_period: float | None = None, t_step: float = 0.0,
                   engine=None) -> ExperimentData:
    """An identification experiment on the simulated device (exact ZOH at ``dt``).

    ``kind``: "step", "chirp" (``f0``..``f1`` [Hz], default 10 Hz to min(0.45/dt, 5 kHz),
    ``method`` "log" or "linear") or "prbs" (``clock_period`` [s], default dt). Offset and
    amplitude [N] default to :func:`~flexgripper.control.excitation.safe_levels` for this
    signal (peak force and peak simulated stress within ``fraction`` of yield, forces inside
    the actuator's limits); given ones are used as they are (the simulator saturates at the
    limits, and the provenance records the peak stress ratio). The device starts at rest;
    the other actuators hold 0 N. ``noise`` [m]: standard deviation of white Gaussian sensor
    noise added to y (seeded by ``seed``, which also picks the PRBS register state).
    """
    from ..dynamics import Engine
    from . import excitation as ex

    p = Problems("experiment")
    if kind not in _KINDS:
        p.add("kind", f"must be one of {', '.join(_KINDS)}, got {kind!r}")
    if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
        p.add("dt", f"must be a finite sampling period > 0 [s], got {dt!r}")
    nact = len(model.actuator_names)
    if isinstance(actuator, bool) or not isinstance(actuator, (int, np.integer)) or not (
            0 <= actuator < nact):
        p.add("actuator", f"must be an actuator index from 0 to {nact - 1}, got {actuator!r}")
    if not (isinstance(noise, (int, float, np.floating)) and math.isfinite(noise) and noise >= 0):
        p.add("noise", f"must be a finite standard deviation >= 0 [m], got {noise!r}")
    p.raise_if_any()
    dt = float(dt)
    dur = float(duration) if duration is not None else _default_duration(kind, dt)
    params: dict = {"kind": kind, "duration": dur}
    if kind == "step":
        shape = ex.step(dur, dt, amplitude=1.0, t_step=t_step)
        params["t_step"] = float(t_step)
    elif kind == "chirp":
        lo = 10.0 if f0 is None else f0
        hi = min(0.45 / dt, 5000.0) if f1 is None else f1
        shape = ex.chirp(dur, dt, f0=lo, f1=hi, amplitude=1.0, method=method)
        params.update(f0=float(lo), f1=float(hi), method=method)
    else:
        cp = dt if clock_period is None else clock_period
        shape = ex.prbs(dur, dt, amplitude=1.0, clock_period=cp, seed=seed)
        params.update(clock_period=float(cp), seed=int(seed))
    eng = engine if engine is not None else Engine.build(model)
    given = {}
    for key, value in (("offset", offset), ("amplitude", amplitude)):
        if value is not None:
            try:
                given[key] = float(value)
            except (TypeError, ValueError):
                given[key] = math.nan
            if not math.isfinite(given[key]):
                p.add(key, f"must be a finite force [N], got {value!r}")
    p.raise_if_any()
    if len(given) < 2:
        lv = ex.safe_levels(model, shape, dt, fraction=fraction, actuator=actuator, engine=eng)
        c, a = given.get("offset", lv.offset), given.get("amplitude", lv.amplitude)
        params["levels_rule"] = lv.rule + (" (offset or amplitude given)" if given else "")
    else:
        c, a = given["offset"], given["amplitude"]
        params["levels_rule"] = "given"
    u = c + a * shape
    forces = np.zeros((u.size, nact))
    forces[:, actuator] = u
    tr = eng.new().run(forces, dt)
    applied = tr.force[:, actuator]
    y = tr.outputs[0, :-1]                      # sample k: before force k acts
    params.update(offset=c, amplitude=a, peak_force=float(np.abs(applied).max()),
                  peak_stress_ratio=ex.peak_stress(eng, tr.force, dt),   # between samples too
                  saturated_samples=int(np.count_nonzero(tr.saturated[:, actuator])))
    name, axis = model.spec.controlled_output
    axis_name = AXES[axis]
    prov = {"source": "simulation", "mechanism": model.spec.name,
            "mechanism_file": Path(str(model.spec.source_path)).name,
            "mechanism_sha256": _sha256_text(model.spec.source_text),
            "experiment": params, "sampling_period": dt,
            "simulator": f"flexgripper.dynamics.Engine ({eng.size} of {model.ndof} modes "
                         "integrated, static correction for the rest)"}
    data = ExperimentData(tr.time[:-1], applied, y, dt, 0.0, model.actuator_names[actuator],
                          f"{name}.{axis_name}", _AXIS_UNIT[axis_name], prov)
    return data.with_noise(noise, seed) if noise else data


# --------------------------------------------------------------------------------------------
# recordings


def _pick_topic(topics: dict, wanted: str, default: str, where: str) -> str:
    """``wanted``; for the default name, also the one topic in another namespace."""
    if wanted in topics:
        return wanted
    suffix = default.rsplit("/", 1)[-1]
    cands = [t for t in topics if t.endswith("/" + suffix)]
    if wanted == default and len(cands) == 1:
        return cands[0]
    listed = ", ".join(sorted(topics)) or "none"
    more = (f" ({len(cands)} topics end in /{suffix}: name one)"
            if wanted == default and len(cands) > 1 else "")
    raise InputError([f"no topic {wanted!r} in the recording{more}; topics: {listed}"],
                     where=where)


def _file_sha256(paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


_FORCE_TOPIC, _POINT_TOPIC = "/gripper/force_command", "/gripper/point_c"
_STAMPED_TOPIC = "/gripper/joint_command"


def recorded_spec(meta: dict | None, where: str = "recording"):
    """(MechanismSpec or None, note): the mechanism stored in a recording's run metadata
    (``mechanism``; ``mechanism_yaml`` in older files), parsed, not assembled."""
    import yaml

    from ..mechanism import parse_mechanism

    text = (meta or {}).get("mechanism") or (meta or {}).get("mechanism_yaml")
    if not text:
        return None, "the recording holds no mechanism in its run metadata"
    try:
        return parse_mechanism(yaml.safe_load(text), text,
                               f"{where}: run metadata 'mechanism'"), ""
    except (InputError, yaml.YAMLError) as exc:
        return None, f"the mechanism in the run metadata does not load: {exc}"


def load_recording(path, *, dt: float | None = None, force_topic: str = _FORCE_TOPIC,
                   point_topic: str = _POINT_TOPIC, actuator: int = 0,
                   axis: str | None = None,
                   rest_force: float | None = None) -> ExperimentData:
    """Force commands and point C of an MCAP recording (a bag folder or an .mcap file, ours
    or ``ros2 bag record -s mcap``'s), on a uniform grid.

    - Clock: a force command has only its log time (the recorder's receive time [ns]).
      Point C's sample instant is its header stamp when the stamps advance with the
      samples (else its log time). Stamps within 1 s of the log times are on the
      recorder's clock; others (a node on simulated time) are another clock, and the
      command times are mapped onto it by the straight line through point C's (stamp, log
      time) pairs -- which then takes point C's transport delay for the commands' too.
      With stamps, the alignment does not depend on when a node publishes a sample.
    - The grid: t_k = t_0 + k dt over point C's samples. Each sample gets its slot k from
      its interval to the previous one (so timing jitter up to a quarter period is
      absorbed), then t_0 and dt (unless ``dt`` [s] is given) are fitted through all
      samples: the mean sampling period, not thrown off by a drifting clock or by gaps.
      A ``dt`` longer than point C's period decimates it (right when the commands change
      only on that grid).
    - y[k]: the sample in slot k (a second one in the same slot is dropped); a slot
      without a sample -- a gap -- is NaN: the identification leaves it out while the
      force, known throughout, carries the model's state across. Nothing is interpolated.
      The uniform grid ignores the jitter itself (an error of jitter x slope of y).
    - u[k]: the last force command logged before the point-C sample of slot k + 1 (by log
      time, the recorder's clock; interpolated for a missing sample): the simulation node
      steps from t_k to t_k+1 with the command it holds when it steps, so a command sent
      in reply to sample k (logged after it) acts over [t_k, t_k+1) -- zero-order hold, as
      the node applies it. Commands hold between messages, so a gap in commands is a held
      force.
    - Displacement: point C's pose (frame gripper_base) minus its mean over the samples
      before the first command (the first sample if there are none): the device is
      assumed at rest when the recording starts, under ``rest_force`` [N] (default 0 N,
      as the simulation node starts; give the force if a recording starts elsewhere).
    - ``axis``: x, y or theta of the pose (theta from the quaternion); default the
      mechanism's controlled axis when the recording's run metadata hold it, else x.
    """
    from ..recording import BagReader

    where = str(path)
    reader = BagReader(path)
    summary = reader.summary()
    if force_topic == _FORCE_TOPIC and not any(
            t.endswith("/force_command") and summary.topics[t].count for t in summary.topics):
        try:                        # the force commands came stamped (lockstep, ros2_control)
            force_topic = _pick_topic(summary.topics, _STAMPED_TOPIC, _STAMPED_TOPIC, where)
        except InputError:
            pass
    ft = _pick_topic(summary.topics, force_topic, _FORCE_TOPIC, where)
    pt = _pick_topic(summary.topics, point_topic, _POINT_TOPIC, where)
    spec, _ = recorded_spec(summary.run_metadata, where)
    mech_name, controlled, act_name = None, None, "force"
    if spec is not None:
        mech_name = spec.name
        if isinstance(actuator, (int, np.integer)) and 0 <= actuator < len(spec.actuators):
            act_name = spec.actuators[actuator].name
        controlled = (spec.controlled_output[0], AXES[spec.controlled_output[1]])
    if axis is None:
        axis = controlled[1] if controlled else "x"
    if axis not in AXES:
        raise InputError([f"axis: must be x, y or theta, got {axis!r}"])
    if isinstance(actuator, bool) or not isinstance(actuator, (int, np.integer)) or actuator < 0:
        raise InputError([f"actuator: must be an index >= 0, got {actuator!r}"])

    tc, fc, sc, bad = [], [], [], 0
    for i, m in enumerate(reader.messages(ft)):
        data, col = getattr(m.msg, "data", None), actuator
        if data is None:           # a JointState: the actuator's effort, found by its name
            data = getattr(m.msg, "effort", None)
            names = list(getattr(m.msg, "name", ()))
            col = names.index(act_name) if act_name in names else actuator
        if data is None:
            raise InputError([f"{ft}: message {i} is not a Float64MultiArray or a JointState "
                              f"(type {m.type})"], where=where)
        vals = list(data)
        if len(vals) <= col:
            raise InputError([f"{ft}: message {i} (log time {m.log_time_ns} ns) has "
                              f"{len(vals)} value(s); actuator {actuator} needs "
                              f"{actuator + 1}"], where=where)
        v = float(vals[col])
        if not math.isfinite(v):
            bad += 1               # the device refuses it and keeps the last command
            continue
        tc.append(m.log_time_ns)
        fc.append(v)
        if hasattr(m.msg, "effort"):
            sc.append(_stamp_ns(m.msg))
    tp, yp, ts = [], [], []
    for i, m in enumerate(reader.messages(pt)):
        pose = getattr(m.msg, "pose", None)
        if pose is None:
            raise InputError([f"{pt}: message {i} is not a PoseStamped (type {m.type})"],
                             where=where)
        if axis == "theta":
            q = pose.orientation
            val = 2.0 * math.atan2(float(q.z), float(q.w))
        else:
            val = float(getattr(pose.position, axis))
        tp.append(m.log_time_ns)
        yp.append(val)
        ts.append(_stamp_ns(m.msg))
    lost = {t: summary.topics[t].count - n for t, n in ((ft, len(tc) + bad), (pt, len(tp)))
            if summary.topics[t].count > n}
    damage = list(reader.problems) + [
        f"{t}: {n} of {summary.topics[t].count} message(s) lost in corrupt chunks"
        for t, n in lost.items()]
    why = f" (the recording is damaged: {'; '.join(damage)})" if damage else ""
    if len(tc) == 0:
        raise InputError([f"{ft}: no (finite) force command in the recording{why}"],
                         where=where)
    if len(tp) < 3:
        raise InputError([f"{pt}: {len(tp)} point-C sample(s); need at least 3{why}"],
                         where=where)
    tc, fc = np.asarray(tc, dtype=np.int64), np.asarray(fc)
    tp, yp = np.asarray(tp, dtype=np.int64), np.asarray(yp)
    ts = np.asarray(ts, dtype=np.int64)
    op = np.argsort(tp, kind="stable")
    tp, yp, ts = tp[op], yp[op], ts[op]
    good = np.isfinite(yp)
    tp, yp, ts = tp[good], yp[good], ts[good]
    if tp.size < 3:
        raise InputError([f"{pt}: fewer than 3 finite point-C samples"], where=where)
    tl = tp.copy()              # the recorder's clock, on which the commands are too
    # the samples' clock: header stamps if they advance with the samples, else log times
    clock = "log times (both topics)"
    lat = np.diff(ts)
    if np.all(lat >= 0) and np.count_nonzero(lat) >= 0.9 * lat.size:
        if np.median(np.abs(tp - ts)) < 1e9:
            clock = "header stamps (point C), log times (force commands)"
        else:       # another clock (simulated time)
            clock = ("header stamps (point C, another clock than the recorder's; force "
                     "commands placed by their log times among point C's)")
        tp = ts
    oc = np.argsort(tc, kind="stable")
    tc, fc = tc[oc], fc[oc]
    sc = np.asarray(sc, dtype=np.int64)[oc] if len(sc) == oc.size else None
    if sc is not None and not (tp is ts and np.mean(np.isin(sc, ts)) > 0.9):
        sc = None                  # stamps that are not the samples' own: use log times

    # the grid: slot of each sample by its interval from the previous one (robust to jitter
    # up to a quarter period), then the line t = t0 + k dt fitted through all of them
    rel = (tp - tp[0]).astype(float)
    gaps_ns = np.diff(rel)
    med = float(np.median(gaps_ns))
    if not med > 0:
        raise InputError([f"{pt}: the samples do not advance in time (median interval 0)"],
                         where=where)
    if dt is not None:
        if not (isinstance(dt, (int, float, np.floating)) and math.isfinite(dt) and dt > 0):
            raise InputError([f"dt: must be a finite sampling period > 0 [s], got {dt!r}"])
        if float(dt) * 1e9 < 0.9 * med:
            raise InputError([f"dt: {dt:g} s is shorter than point C's sampling period "
                              f"({med * 1e-9:g} s): the grid would repeat samples"])
    step_ns = float(dt) * 1e9 if dt is not None else med
    k = np.concatenate([[0], np.cumsum(np.maximum(np.rint(gaps_ns / step_ns), 0))])
    for _ in range(3):
        if dt is None and k[-1] > 0:
            step_ns, t0_ns = np.polyfit(k, rel, 1)
        else:
            t0_ns = float(np.median(rel - k * step_ns))
        k = np.rint((rel - t0_ns) / step_ns).astype(np.int64)
    k -= k.min()
    t0_ns = float(np.median(rel - k * step_ns))
    n = int(k.max()) + 1
    grid = t0_ns + step_ns * np.arange(n)      # [ns] from the first sample (float64: exact
    y = np.full(n, np.nan)                     # enough relative to it, not to 1970)
    sample_t = grid.copy()
    first = np.ones(tp.size, dtype=bool)
    first[1:] = k[1:] != k[:-1]                 # a second sample in one slot is dropped
    y[k[first]] = yp[first]
    sample_t[k[first]] = rel[first]
    dropped = int(np.count_nonzero(~first))
    runs = _runs(np.isnan(y))
    # force held over slot k: the last command logged before the next slot's sample (its
    # log time interpolated if it is missing) -- the device steps from t_k to t_k+1 with
    # the command it holds at t_k+1, which a controller sends in reply to sample k; log
    # times, the recorder's one clock, decide what came before what
    log_k = np.interp(np.arange(n + 1), k[first],
                      (tl[first] - tl[0]).astype(float), right=np.nan)
    if np.isnan(log_k[-1]):                  # after the last sample: one period on
        log_k[-1] = log_k[-2] + float(np.median(np.diff(tl))) if tl.size > 1 else np.inf
    idx = np.searchsorted((tc - tl[0]).astype(float), log_k[1:], side="left") - 1
    if sc is not None:
        # stamped commands (joint_command) name the sample they answer: the force held over
        # slot k is the newest command stamped with sample k's stamp or before
        stamp_k = np.interp(np.arange(n), k[first], rel[first])
        so = np.argsort(sc, kind="stable")
        idx = so[np.clip(np.searchsorted((sc[so] - tp[0]).astype(float), stamp_k,
                                         side="right") - 1, 0, None)]
        idx = np.where(sc[so][0] - tp[0] <= stamp_k, idx, -1)
        clock = "header stamps (point C and the stamped force commands)"
    rest = 0.0 if rest_force is None else float(rest_force)
    u = np.where(idx >= 0, fc[np.clip(idx, 0, None)], rest)
    before = tl < tc[0]
    origin = float(np.mean(yp[before])) if np.any(before) else float(yp[0])
    notes = []
    if tc[0] < tl[0]:
        notes.append("the first force command precedes every point-C sample: the first "
                     f"sample is taken as the rest position (under {rest:g} N)")
    if bad:
        notes.append(f"{bad} non-finite force command(s) ignored (the device keeps the last)")
    jitter = (rel[first] - grid[k[first]]) * 1e-9
    dts = step_ns * 1e-9
    prov = {"source": "recording", "recording": str(path),
            "recording_files": [str(p) for p in reader.files],
            "recording_sha256": _file_sha256(reader.files),
            "truncated": bool(reader.truncated),
            "topics": {"force": ft, "point": pt, "axis": axis}, "clock": clock,
            "sampling_period": dts,
            "grid": {"samples": int(n), "missing": int(np.count_nonzero(np.isnan(y))),
                     "gaps": len(runs),
                     "longest_gap": max((b - a for a, b in runs), default=0),
                     "dropped_samples": dropped,
                     "jitter_rms": float(np.sqrt(np.mean(jitter ** 2))) if jitter.size else 0.0,
                     "jitter_max": float(np.abs(jitter).max()) if jitter.size else 0.0,
                     "force_commands": int(tc.size), "origin": origin},
            "notes": notes, "damage": damage, "lost_messages": lost}
    if spec is not None:
        prov["mechanism"] = mech_name or "unknown"
        prov["mechanism_sha256"] = _sha256_text(spec.source_text)
    if reader.truncated:
        notes.append(f"recording truncated: {reader.problem}")
    notes.extend(f"damaged: {d}" for d in damage)
    out_name = f"{controlled[0] if controlled else 'C'}.{axis}"
    return ExperimentData((grid - grid[0]) * 1e-9, u, y - origin, dts, rest, act_name, out_name,
                          _AXIS_UNIT[axis], prov)


def _stamp_ns(msg) -> int:
    """A message's header stamp [ns]; 0 without one."""
    from ..msgs import to_ns

    try:
        return to_ns(msg.header.stamp)
    except (AttributeError, TypeError, ValueError):
        return 0


def _runs(mask: np.ndarray) -> list:
    """(start, stop) of the runs of True in ``mask``."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))


# ============================================================================================
# the model: a sum of modes, simulated exactly with the zero-order hold


@dataclass(frozen=True)
class _Modal:
    """G(s) = sum_i w_i^2 (g_i + h_i s / w_i) / (s^2 + 2 zeta_i w_i s + w_i^2)
    + sum_j g_j a_j / (s + a_j) + d  [output per N]."""

    pairs: tuple = ()          # (w [rad/s], zeta, g, h)
    reals: tuple = ()          # (a [1/s], g)
    d: float = 0.0

    @property
    def order(self) -> int:
        return 2 * len(self.pairs) + len(self.reals)

    @property
    def dc_gain(self) -> float:
        return float(sum(p[2] for p in self.pairs) + sum(r[1] for r in self.reals) + self.d)

    def polynomials(self):
        """(numerator, denominator), descending powers of s, denominator monic."""
        terms = [(np.array([h * w, g * w * w]), np.array([1.0, 2 * z * w, w * w]))
                 for w, z, g, h in self.pairs]
        terms += [(np.array([g * a]), np.array([1.0, a])) for a, g in self.reals]
        den = np.array([1.0])
        for _, dd in terms:
            den = np.polymul(den, dd)
        num = np.zeros(1)
        for i, (nn, _) in enumerate(terms):
            rest = np.array([1.0])
            for j, (_, dd) in enumerate(terms):
                if j != i:
                    rest = np.polymul(rest, dd)
            num = np.polyadd(num, np.polymul(nn, rest))
        if self.d:
            num = np.polyadd(num, self.d * den)
        return np.trim_zeros(num, "f") if np.any(num) else np.zeros(1), den

    def poles(self) -> list:
        out = []
        for w, z, _, _ in self.pairs:
            if z < 1:
                out.append(complex(-z * w, w * math.sqrt(1 - z * z)))
            else:
                r = w * math.sqrt(z * z - 1)
                out += [complex(-z * w + r, 0.0), complex(-z * w - r, 0.0)]
        out += [complex(-a, 0.0) for a, _ in self.reals]
        return out

    def simulate(self, u, dt) -> np.ndarray:
        """y[k] at t_k, before u[k] acts, from rest (u: force deviation, held)."""
        B = _basis([(w, z) for w, z, _, _ in self.pairs], [a for a, _ in self.reals],
                   np.asarray(u, dtype=float), dt, bool(self.d))
        theta = [v for _, _, g, h in self.pairs for v in (g, h)]
        theta += [g for _, g in self.reals]
        if self.d:
            theta.append(self.d)
        return B @ np.asarray(theta) if theta else np.zeros(len(u))


def _basis(pairs, reals, u, dt, feedthrough) -> np.ndarray:
    """Columns: responses (sampled before each new force) to u of w^2/(s^2+2 zeta w s+w^2),
    w s/(...) per pair, a/(s+a) per real pole, and u delayed one sample (feedthrough)."""
    from scipy.signal import lfilter

    from ..dynamics.zoh import oscillator_zoh

    cols = []
    if pairs:
        w = np.array([p[0] for p in pairs])
        z = np.array([p[1] for p in pairs])
        E, G = oscillator_zoh(w, z, dt)
        for i in range(w.size):
            e00, e01, e10, e11 = E[0, 0, i], E[0, 1, i], E[1, 0, i], E[1, 1, i]
            g0, g1 = G[0, i], G[1, i]
            a = [1.0, -(e00 + e11), e00 * e11 - e01 * e10]
            q = lfilter([0.0, g0, e01 * g1 - e11 * g0], a, u)
            v = lfilter([0.0, g1, e10 * g0 - e00 * g1], a, u)
            cols += [w[i] * w[i] * q, w[i] * v]
    for a in reals:
        al = math.exp(-a * dt)
        cols.append(lfilter([0.0, 1.0 - al], [1.0, -al], u))
    if feedthrough:
        cols.append(np.concatenate([[0.0], u[:-1]]))
    return np.column_stack(cols) if cols else np.zeros((u.size, 0))


# ============================================================================================
# step 1: Markov parameters and ERA


def markov_parameters(u, y, m: int) -> np.ndarray:
    """The first m Markov parameters h_0..h_{m-1} of y[k] = sum_j h_j u[k-j] (u = 0 before
    the record) by least squares over every sample with a finite y.

    Same problem as ``control.markov(y, u, m)`` (truncate=False), solved through its normal
    equations: R_ij = sum_k u[k-i] u[k-j] is the Toeplitz matrix of the autocorrelation of
    u (FFT) minus X^T X, X the m-1 regressor rows that would run past the end of the record;
    rows with a missing y are subtracted the same way. O(N log N + m^3), not O(N m^2).
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve, lstsq, toeplitz

    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    N = u.size
    miss = np.flatnonzero(~np.isfinite(y))
    yz = np.where(np.isfinite(y), y, 0.0)
    nfft = 1 << int(math.ceil(math.log2(2 * N)))
    U = np.fft.rfft(u, nfft)
    c = np.fft.irfft(U * np.conj(U), nfft)[:m]              # c_d = sum_l u_l u_{l+d}
    r = np.fft.irfft(np.fft.rfft(yz, nfft) * np.conj(U), nfft)[:m]   # r_j = sum y_k u_{k-j}
    R = toeplitz(c)
    # toeplitz(c) also holds the rows k = N .. N+m-2 of the zero-padded regressor matrix
    if m > 1:
        X = _tail_rows(u, m)
        R -= X.T @ X
    if miss.size:
        Phi = _regressors(u, miss, m)
        R -= Phi.T @ Phi
    try:
        h = cho_solve(cho_factor(R), r)
    except LinAlgError:
        h = lstsq(R, r)[0]
    return h


def _regressors(u, rows, m) -> np.ndarray:
    """Rows phi_k = [u_k, u_{k-1}, ..., u_{k-m+1}] (u = 0 outside the record) for k in rows."""
    k = np.asarray(rows)[:, None] - np.arange(m)[None, :]
    valid = (k >= 0) & (k < u.size)
    return np.where(valid, u[np.clip(k, 0, u.size - 1)], 0.0)


def _tail_rows(u, m) -> np.ndarray:
    """The regressor rows k = N .. N+m-2 (past the end; u = 0 there)."""
    return _regressors(u, np.arange(u.size, u.size + m - 1), m)


def _era_poles(h, order, dt, rows=None):
    """Discrete poles of an ERA realization (python-control) of the Markov parameters."""
    import control

    m = h.size
    size = rows if rows is not None else min(150, (m - 2) // 2)
    sysd, S = control.eigensys_realization(h, order, m=size, n=size)
    return np.linalg.eigvals(np.atleast_2d(sysd.A)), S


# ============================================================================================
# step 2: discrete -> continuous poles, with the aliasing branch


def _continuous_poles(z, dt):
    """Pairs (w, zeta) and real poles a of the discrete poles z, principal branch
    (s = log z / dt, damped frequency below the Nyquist frequency). Only a start for the
    refinement: an unstable pole is reflected inside the unit circle, a negative real one
    (no real continuous equivalent) becomes a real pole of the same decay."""
    pairs, reals = [], []
    for zi in z:
        mag = abs(zi)
        if mag >= 1.0:
            mag = 1.0 / mag if mag > 1.0 else 1.0 - 1e-9
        mag = max(mag, 1e-8)
        ang = math.atan2(zi.imag, zi.real)
        sigma = -math.log(mag) / dt
        if abs(zi.imag) <= 1e-12 * max(abs(zi), 1e-300):
            reals.append(max(sigma, 1e-6 / dt))
        elif ang > 0:
            w = math.hypot(sigma, ang / dt)
            pairs.append((w, max(sigma / w, 1e-6)))
    return pairs, reals


def _place(pairs, hints, dt):
    """The pairs with each hint [Hz] moving the pair nearest to it onto the alias branch
    nearest to it: damped frequency f_d -> |k/dt +- f_d| (the samples cannot tell these
    apart; the decay rate zeta w stays). Pairs and hints are matched one to one, closest
    first."""
    fs = 1.0 / dt
    cand = []
    for i, (w, z) in enumerate(pairs):
        sigma, fa = z * w, w * math.sqrt(max(1.0 - z * z, 0.0)) / (2 * math.pi)
        for j, f in enumerate(hints):
            k = round(f / fs)
            fcs = [kk * fs + sign * fa for kk in (k - 1, k, k + 1) for sign in (1, -1)]
            fc = min((c for c in fcs if c > 0), key=lambda c: abs(c - f))
            cand.append((abs(fc - f), i, j, fc, sigma))
    out = list(pairs)
    used_p, used_h = set(), set()
    for _, i, j, fc, sigma in sorted(cand):
        if i in used_p or j in used_h:
            continue
        used_p.add(i)
        used_h.add(j)
        w = math.hypot(sigma, 2 * math.pi * fc)
        out[i] = (w, sigma / w)
    return out


def _strongest(pairs, reals, order, solve):
    """The poles (pairs count 2) that carry most of the fitted output, ``order`` in all;
    (None, None) if they cannot make up exactly ``order``."""
    theta, B = solve(pairs, reals)
    groups, k = [], 0
    for p in pairs:
        groups.append((float(np.linalg.norm(B[:, k:k + 2] @ theta[k:k + 2])), "pair", p))
        k += 2
    for a in reals:
        groups.append((float(np.linalg.norm(B[:, k] * theta[k])), "real", a))
        k += 1
    groups.sort(key=lambda g: -g[0])
    left, pr, rl = order, [], []
    for _, kind, p in groups:
        need = 2 if kind == "pair" else 1
        if need <= left:
            (pr if kind == "pair" else rl).append(p)
            left -= need
        if left == 0:
            return pr, rl
    return None, None


# ============================================================================================
# results


@dataclass(frozen=True)
class Pole:
    """One pole (a complex pair counts once, by its upper member): natural frequency |s|/2pi
    [Hz], damping ratio -Re(s)/|s| (1 for a real pole), and s [1/s]."""

    frequency: float
    damping_ratio: float
    s: complex

    @property
    def is_pair(self) -> bool:
        return self.s.imag != 0.0

    @classmethod
    def of(cls, s: complex) -> "Pole":
        s = complex(s)
        w = abs(s)
        return cls(w / (2 * math.pi), -s.real / w if w > 0 else 1.0, s)


@dataclass(frozen=True)
class Fit:
    """NRMSE [%] of the simulated model (100 = perfect, 0 = as good as the mean)."""

    validation_nrmse: float | None
    estimation_nrmse: float
    validation: str
    n_estimation: int
    n_validation: int


def frequency_hints(values, model, dt: float, option: str = "frequency_hint"):
    """(hints [Hz] or None, what they are) for :func:`identify` from ``values``: ['auto']
    (the model's modes above the Nyquist frequency that carry >= 1 % of the gain; none
    without a model), ['none'], or frequencies [Hz]."""
    values = [values] if isinstance(values, (str, int, float)) else list(values)
    words = [str(w).lower() for w in values]
    if words in (["auto"], ["none"]):
        if words == ["none"] or model is None:
            return None, "none"
        from ..mechanism import modal_table

        nyq = 0.5 / dt
        modes = [m for m in modal_table(model, count=min(model.ndof, 20))
                 if abs(m.participation) >= 0.01 and m.frequency > nyq]
        if not modes:
            return None, "none needed (no mode carrying >= 1 % of the gain above Nyquist)"
        hz = [m.frequency for m in modes]
        return hz, ("the model's modes above Nyquist: "
                    + ", ".join(f"{f:.6g} Hz" for f in hz) + " (prior knowledge: the data "
                    f"fix each frequency modulo {1 / dt:g} Hz)")
    out = []
    for w in values:
        try:
            v = float(w)
        except (TypeError, ValueError):
            v = math.nan
        if not (math.isfinite(v) and v > 0):
            raise InputError([f"{option}: must be frequencies > 0 [Hz], 'auto' or "
                              f"'none', got {w!r}"])
        out.append(v)
    return out, "given: " + ", ".join(f"{v:g} Hz" for v in out)


def nrmse(y, y_model) -> float:
    """100 (1 - ||y - y_model|| / ||y - mean(y)||) [%] over the finite samples of y."""
    y = np.asarray(y, dtype=float)
    ym = np.asarray(y_model, dtype=float)
    ok = np.isfinite(y)
    if ok.sum() < 2:
        return float("nan")
    e = np.linalg.norm(y[ok] - ym[ok])
    d = np.linalg.norm(y[ok] - y[ok].mean())
    return float(100.0 * (1.0 - e / d)) if d > 0 else float("nan")


@dataclass(frozen=True)
class IdentificationResult:
    """An identified transfer function from actuator force [N] to the controlled output.

    ``tf``: continuous-time ``control.TransferFunction`` (s in 1/s; output unit per N);
    ``poles``: sorted by frequency; ``dc_gain`` [output unit per N]; ``fit``: NRMSE on
    validation and estimation data; ``method``: how; ``provenance``: the data's source and
    the identification's settings and date; ``data`` / ``validation_data``: the experiments
    (None when loaded from a file); ``notes``: what the user should know (aliasing...).
    """

    tf: object
    order: int
    dc_gain: float
    poles: tuple
    fit: Fit
    method: str
    sampling_period: float
    input: dict
    output: dict
    provenance: dict
    notes: tuple = ()
    data: ExperimentData | None = None
    validation_data: ExperimentData | None = None
    modal: _Modal | None = field(default=None, repr=False)

    @property
    def numerator(self) -> np.ndarray:
        return np.asarray(self.tf.num[0][0], dtype=float)

    @property
    def denominator(self) -> np.ndarray:
        return np.asarray(self.tf.den[0][0], dtype=float)

    @property
    def nyquist(self) -> float:
        return 0.5 / self.sampling_period

    def simulate(self, u, dt: float | None = None) -> np.ndarray:
        """Output at t_k (before u[k] acts) from rest for the force deviation u (held over
        each period dt, default the identification's), exact zero-order hold."""
        h = self.sampling_period if dt is None else float(dt)
        return self.modal.simulate(np.asarray(u, dtype=float), h)

    def describe(self) -> str:
        unit = self.output.get("unit", "m")
        lines = [f"identified: {self.order} pole(s), {self.input.get('name', 'force')} [N] -> "
                 f"{self.output.get('name', 'output')} [{unit}], sampled every "
                 f"{self.sampling_period:g} s (Nyquist {self.nyquist:g} Hz)",
                 f"  DC gain {self.dc_gain:.6e} {unit}/N"]
        for p in self.poles:
            kind = "pair" if p.is_pair else "real"
            lines.append(f"  pole {kind}: {p.frequency:12.6f} Hz  damping ratio "
                         f"{p.damping_ratio:.6f}")
        f = self.fit
        val = f"{f.validation_nrmse:.3f} %" if f.validation_nrmse is not None else "n/a"
        lines.append(f"  fit (NRMSE): validation {val} ({f.validation}), estimation "
                     f"{f.estimation_nrmse:.3f} %")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        """Plain (YAML/JSON) form: the file format of :func:`save_identified`."""
        f = self.fit
        return {
            "format": FORMAT, "version": VERSION,
            "input": dict(self.input), "output": dict(self.output),
            "units": {"numerator_denominator": "descending powers of s [1/s]; "
                      f"G(s) in {self.output.get('unit', 'm')}/N",
                      "frequency": "Hz", "dc_gain": f"{self.output.get('unit', 'm')}/N",
                      "sampling_period": "s"},
            "order": int(self.order),
            "numerator": [float(v) for v in self.numerator],
            "denominator": [float(v) for v in self.denominator],
            "dc_gain": float(self.dc_gain),
            "poles": [{"frequency": float(p.frequency), "damping_ratio": float(p.damping_ratio),
                       "real": float(p.s.real), "imag": float(p.s.imag)} for p in self.poles],
            "fit": {"validation_nrmse_percent": (None if f.validation_nrmse is None
                                                 else float(f.validation_nrmse)),
                    "estimation_nrmse_percent": float(f.estimation_nrmse),
                    "validation": f.validation, "estimation_samples": int(f.n_estimation),
                    "validation_samples": int(f.n_validation)},
            "method": self.method,
            "sampling_period": float(self.sampling_period),
            "provenance": plain(self.provenance),
            "notes": list(self.notes),
        }


def plain(x, finite: bool = False):
    """``x`` as YAML/JSON-safe builtins (dicts, lists, numbers, strings); ``finite``: NaN
    and inf become None (JSON has no such numbers)."""
    if isinstance(x, dict):
        return {str(k): plain(v, finite) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v, finite) for v in x]
    if isinstance(x, np.ndarray):
        return plain(x.tolist(), finite)
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return None if finite and not math.isfinite(v) else v
    if isinstance(x, (np.integer, int)) and not isinstance(x, bool):
        return int(x)
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if x is None or isinstance(x, str):
        return x
    return str(x)


# ============================================================================================
# identify


METHOD = ("Markov parameters by least squares + ERA (python-control eigensys_realization) "
          "-> continuous poles (log z / dt{branch}) -> output-error refinement of the "
          "continuous modal model, exact zero-order hold (scipy least_squares, variable "
          "projection)")


def identify(data: ExperimentData, order: int = 2, *, validation=0.3,
             feedthrough: bool = False, frequency_hint=None, markov_length: int | None = None,
             refine: bool = True) -> IdentificationResult:
    """A continuous-time transfer function with ``order`` poles (2..8) from ``data``.

    ``validation``: the fraction (0 <= f < 0.9) of the record held out at its end, or a
    second :class:`ExperimentData` (any sampling period) to score the model on.
    ``feedthrough``: add a constant term d (a biproper model: higher modes seen
    quasi-statically); default strictly proper. ``frequency_hint`` [Hz]: a frequency or a
    list, where modes are expected; each picks the aliasing branch of the identified mode
    nearest to it (needed only for modes above the Nyquist frequency 1/(2 dt)).
    ``markov_length``: Markov parameters for the ERA start (default min(500, N/4),
    lengthened up to 2000 until the slowest mode found has decayed by e^-3 within them).
    ``refine=False`` stops after ERA (the start of the refinement; for diagnosis).
    See the module docstring for the method.
    """
    import control
    from scipy.optimize import least_squares

    p = Problems("identify")
    if not isinstance(data, ExperimentData):
        raise InputError([f"data: must be an ExperimentData, got {type(data).__name__}"],
                         where="identify")
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 2 <= order <= 8:
        p.add("order", f"must be a whole number of poles from 2 to 8, got {order!r}")
    val_data = None
    if isinstance(validation, ExperimentData):
        val_data, frac = validation, 0.0
    else:
        try:
            frac = float(validation if validation is not None else 0.0)
        except (TypeError, ValueError):
            frac = float("nan")
        if not (0.0 <= frac < 0.9):
            p.add("validation", f"must be a fraction in [0, 0.9) of the record, or "
                                f"ExperimentData, got {validation!r}")
            frac = 0.0
    hints = []
    if frequency_hint is not None:
        for h in np.atleast_1d(np.asarray(frequency_hint, dtype=object)).tolist():
            try:
                hv = float(h)
            except (TypeError, ValueError):
                hv = float("nan")
            if not (math.isfinite(hv) and hv > 0):
                p.add("frequency_hint", f"must be frequencies > 0 [Hz], got {frequency_hint!r}")
                break
            hints.append(hv)
    p.raise_if_any()
    dt = data.dt
    n_est = data.n - int(round(frac * data.n))
    u = data.u - data.rest_force
    y = data.y
    ue, ye = u[:n_est], y[:n_est]
    valid = np.isfinite(ye)
    if valid.sum() < 10 * order + 20:
        raise InputError([f"data: {int(valid.sum())} usable estimation samples; need at "
                          f"least {10 * order + 20}"], where="identify")
    scale = float(np.std(ye[valid]))
    if not scale > 0 or not np.any(ue != 0):
        raise InputError(["data: the output (or the force) does not vary: nothing to "
                          "identify"], where="identify")
    m = int(markov_length) if markov_length is not None else min(MARKOV_LENGTH, n_est // 4)
    if m < 2 * order + 6 or m > n_est // 2:
        raise InputError([f"markov_length: must be from {2 * order + 6} to {n_est // 2} for "
                          f"{n_est} estimation samples, got {m}"], where="identify")
    notes: list = []
    h = markov_parameters(ue, ye, m)
    z, _ = _era_poles(h, int(order), dt)
    if markov_length is None:
        # the impulse response should have decayed (by e^-3) within the Markov parameters:
        # lengthen them for a slow mode (the slowest decaying complex pair found)
        mag = np.abs(z[(np.abs(z.imag) > 0) & (np.abs(z) < 1)])
        if mag.size:
            want = int(math.ceil(3.0 / -math.log(float(mag.max()))))
            if want > 1.2 * m:
                m = max(m, min(want, MARKOV_LENGTH_MAX, n_est // 4))
                h = markov_parameters(ue, ye, m)

    def solve(pr, rl):
        B = _basis(pr, rl, ue, dt, feedthrough)[valid]
        theta, *_ = np.linalg.lstsq(B, ye[valid], rcond=None)
        return theta, B

    def cost(pr, rl):
        theta, B = solve(pr, rl)
        return float(np.sum(((B @ theta - ye[valid]) / scale) ** 2))

    # starts: ERA of the requested order, and of higher orders reduced to the requested one
    # by keeping the poles that carry most of the output (noise and poorly excited
    # directions of the Markov estimate make spurious poles; the data say which matter)
    starts = []
    size = min(150, (m - 2) // 2)
    for r in sorted({int(order), int(order) + 2, int(order) + 4, 2 * int(order) + 2}):
        if r > size:
            continue
        pr, rl = _continuous_poles(_era_poles(h, r, dt)[0], dt)
        if r > order:
            pr, rl = _strongest(pr, rl, int(order), solve)
            if pr is None:
                continue
        starts.append((cost(pr, rl), pr, rl, r))
    starts.sort(key=lambda c: c[0])

    def pack(pr, rl):
        return np.array([v for w, zz in pr for v in (math.log(w), math.log(zz))]
                        + [math.log(a) for a in rl])

    def unpack(x, npairs):
        pr = [(math.exp(x[2 * i]), math.exp(x[2 * i + 1])) for i in range(npairs)]
        rl = [math.exp(v) for v in x[2 * npairs:]]
        return pr, rl

    best = None
    for c0, pr, rl, r in starts[:2 if refine else 1]:
        if hints:                   # the cost is the same on every branch: place them now
            pr = _place(pr, hints, dt)
        x = pack(pr, rl)
        sol = None
        if refine:
            # ln w within [1 mHz, 1000 fs], ln zeta within [1e-5, 1e3]: a spurious mode
            # fitting noise cannot drift off to zero damping or infinite frequency
            lw = (math.log(2 * math.pi * 1e-3), math.log(2 * math.pi * 1e3 / dt))
            lz = (math.log(1e-5), math.log(1e3))
            lo = np.array([b for _ in pr for b in (lw[0], lz[0])] + [lw[0]] * len(rl))
            hi = np.array([b for _ in pr for b in (lw[1], lz[1])] + [lw[1]] * len(rl))
            npairs = len(pr)

            def residual(x):
                p_, r_ = unpack(x, npairs)
                theta, B = solve(p_, r_)
                return (B @ theta - ye[valid]) / scale

            sol = least_squares(residual, np.clip(x, lo + 1e-9, hi - 1e-9),
                                bounds=(lo, hi), method="trf", x_scale=1.0, xtol=1e-10,
                                ftol=1e-10, gtol=1e-10, max_nfev=40 * (x.size + 1))
            x = sol.x
        c1 = cost(*unpack(x, len(pr)))
        if best is None or c1 < best[0]:
            best = (c1, x, len(pr), sol, r)
    _, x, npairs, sol, era_order = best
    if sol is not None and sol.status == 0:
        notes.append(f"the refinement stopped at its limit of {sol.nfev} evaluations "
                     "(poles the data hardly determine: a lower order may do)")
    elif sol is not None and not sol.success:
        notes.append(f"the refinement stopped: {sol.message}")
    pr, rl = unpack(x, npairs)
    theta, _ = solve(pr, rl)
    k = 0
    mp = []
    for w, zz in pr:
        mp.append((w, zz, float(theta[k]), float(theta[k + 1])))
        k += 2
    mr = []
    for a in rl:
        mr.append((a, float(theta[k])))
        k += 1
    d = float(theta[k]) if feedthrough else 0.0
    modal = _Modal(tuple(mp), tuple(mr), d)
    nyq = 0.5 / dt
    for w, zz, _, _ in modal.pairs:
        fd = w * math.sqrt(max(1.0 - zz * zz, 0.0)) / (2 * math.pi)
        if fd > nyq:
            fa = abs(fd - round(fd * dt) / dt)
            notes.append(f"the mode at {w / (2 * math.pi):.6g} Hz is above the Nyquist "
                         f"frequency {nyq:g} Hz: the samples see it ring at {fa:.6g} Hz and "
                         f"fix its frequency only modulo {1 / dt:g} Hz (frequency_hint "
                         "placed it); its decay rate zeta w and gain they fix")
    num, den = modal.polynomials()
    tf = control.tf(num, den)
    poles = tuple(sorted((Pole.of(s) for s in modal.poles() if s.imag >= 0),
                         key=lambda q: (q.frequency, q.damping_ratio)))
    # fit
    ysim = modal.simulate(u, dt)
    est_fit = nrmse(ye, ysim[:n_est])
    if val_data is not None:
        yv = modal.simulate(val_data.u - val_data.rest_force, val_data.dt)
        v_fit = nrmse(val_data.y, yv)
        vdesc = ("a second experiment: " + _describe_source(val_data.provenance))
        n_val = int(np.count_nonzero(np.isfinite(val_data.y)))
    elif n_est < data.n:
        v_fit = nrmse(y[n_est:], ysim[n_est:])
        vdesc = (f"the last {100 * frac:g} % of the record (t >= {data.t[n_est]:g} s), not "
                 "used for fitting")
        n_val = int(np.count_nonzero(np.isfinite(y[n_est:])))
    else:
        v_fit, vdesc, n_val = None, "none (validation = 0)", 0
    fit = Fit(v_fit, est_fit, vdesc, int(valid.sum()), n_val)
    if val_data is None and n_est < data.n:
        yv_ = y[n_est:][np.isfinite(y[n_est:])]
        if yv_.size > 1 and np.std(yv_) < 0.05 * scale:
            notes.append("the held-out end of the record hardly moves (a settled step?): "
                         "its NRMSE says little; validate on a second experiment")
    if v_fit is not None and math.isfinite(v_fit) and v_fit < 50.0:
        notes.append(f"WARNING: the model predicts the validation data poorly (NRMSE "
                     f"{v_fit:.4g} %; 100 % is exact, 0 % no better than its mean): do not "
                     f"design from it without a better experiment")
    for i in range(len(mp)):
        for j in range(i + 1, len(mp)):
            (w1, z1, *_), (w2, z2, *_) = mp[i], mp[j]
            if abs(w1 - w2) < 2 * max(z1, z2, 1e-3) * max(w1, w2):
                notes.append(f"two modes nearly coincide ({w1 / 2 / math.pi:.6g} and "
                             f"{w2 / 2 / math.pi:.6g} Hz): the order is probably higher than "
                             "the data support")
    method = METHOD.format(branch=", the branch nearest frequency_hint" if hints else
                           ", principal branch: below the Nyquist frequency")
    method += "; feedthrough" if feedthrough else "; strictly proper"
    if not refine:
        method += " (refinement off)"
    prov = dict(data.provenance)
    prov["identification"] = {
        "date": _now(), "order": int(order), "feedthrough": bool(feedthrough),
        "markov_length": m, "frequency_hint": hints or None,
        "start": f"the {order} poles of an order-{era_order} ERA realization"
                 + (" that carry most of the output" if era_order > order else ""),
        "estimation_samples": int(valid.sum()),
        "software": _software()}
    if val_data is not None:
        prov["validation_data"] = plain(val_data.provenance)
    return IdentificationResult(
        tf, int(order), modal.dc_gain, poles, fit, method, dt,
        {"name": data.input_name, "quantity": "force", "unit": "N"},
        {"name": data.output_name, "quantity": "displacement" if data.output_unit == "m"
         else "rotation", "unit": data.output_unit},
        prov, tuple(dict.fromkeys(notes)), data, val_data, modal)


def _software() -> str:
    import control
    import scipy

    from .. import __version__

    return (f"flexgripper {__version__}, python-control {control.__version__}, scipy "
            f"{scipy.__version__}, numpy {np.__version__}")


def _describe_source(prov: dict) -> str:
    if prov.get("source") == "simulation":
        e = prov.get("experiment", {})
        s = f"simulated {e.get('kind', '?')} on {prov.get('mechanism', '?')}"
        if "seed" in e:
            s += f" (seed {e['seed']})"
        return s
    if prov.get("source") == "recording":
        return f"recording {prov.get('recording')}"
    return "given data"


# ============================================================================================
# comparison with the mechanism model


def model_frequency_response(model, omega, actuator: int = 0) -> np.ndarray:
    """The model's own frequency response from actuator force to the controlled output at
    omega [rad/s] (complex, output unit per N), every mode included:
    sum_i (c phi_i)(phi_i^T b) / (w_i^2 - w^2 + 2 j zeta_i w_i w), exact for the model's
    proportional (Rayleigh or modal) damping."""
    w = np.asarray(omega, dtype=float)
    c = model.controlled @ model.modes
    b = model.modes.T @ model.input_matrix[:, actuator]
    wi = model.omegas
    zi = model.damping_ratios
    den = wi[None, :] ** 2 - w[:, None] ** 2 + 2j * zi[None, :] * wi[None, :] * w[:, None]
    return (c * b / den).sum(axis=1)


@dataclass(frozen=True)
class ComparisonRow:
    """An identified pole beside the model mode nearest to it (None if no mode is)."""

    identified: Pole
    mode: object                   # flexgripper.mechanism.ModeRow or None
    frequency_error: float | None  # relative: identified / model - 1
    damping_error: float | None
    aliased: bool                  # the model mode is above the data's Nyquist frequency


@dataclass(frozen=True)
class Comparison:
    """Identified poles and DC gain beside the model's first modes and static gain."""

    rows: tuple
    dc_gain: float
    static_gain: float
    dc_gain_error: float           # relative
    modes: tuple                   # the model's first modes (ModeRow), with participation
    nyquist: float
    mechanism: str
    output: str
    notes: tuple = ()

    @property
    def first_mode(self) -> ComparisonRow | None:
        """The row of the model's first mode that carries point C's gain, if matched."""
        rows = [r for r in self.rows if r.mode is not None]
        return min(rows, key=lambda r: r.mode.number) if rows else None

    def describe(self) -> str:
        unit = "m/N" if not self.output.endswith("theta") else "rad/N"
        lines = [f"against the model {self.mechanism} ({self.output}):",
                 f"  DC gain  identified {self.dc_gain:.6e} {unit}   model static "
                 f"{self.static_gain:.6e} {unit}   error {100 * self.dc_gain_error:+.4f} %"]
        for r in self.rows:
            p = r.identified
            if r.mode is None:
                lines.append(f"  pole {p.frequency:12.6f} Hz  zeta {p.damping_ratio:.6f}   "
                             "(no model mode near it)")
                continue
            m = r.mode
            lines.append(
                f"  pole {p.frequency:12.6f} Hz  zeta {p.damping_ratio:.6f}   model mode "
                f"{m.number}: {m.frequency:12.6f} Hz  zeta {m.damping_ratio:.6f}   error "
                f"f {100 * r.frequency_error:+.4f} %  zeta {100 * r.damping_error:+.3f} %"
                + ("  (above Nyquist)" if r.aliased else ""))
        lines.append("  model's first modes (share of the static gain at the output):")
        for m in self.modes:
            above = "  above Nyquist" if m.frequency > self.nyquist else ""
            lines.append(f"    {m.number:3d}  {m.frequency:14.6f} Hz  zeta "
                         f"{m.damping_ratio:.4f}  share {100 * m.participation:9.5f} %{above}")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        return {"mechanism": self.mechanism, "output": self.output,
                "dc_gain": self.dc_gain, "static_gain": self.static_gain,
                "dc_gain_error": self.dc_gain_error,
                "poles": [{"frequency": r.identified.frequency,
                           "damping_ratio": r.identified.damping_ratio,
                           "model_mode": None if r.mode is None else r.mode.number,
                           "model_frequency": None if r.mode is None else r.mode.frequency,
                           "model_damping_ratio": (None if r.mode is None
                                                   else r.mode.damping_ratio),
                           "frequency_error": r.frequency_error,
                           "damping_error": r.damping_error, "above_nyquist": r.aliased}
                          for r in self.rows],
                "model_modes": [{"number": m.number, "frequency": m.frequency,
                                 "damping_ratio": m.damping_ratio,
                                 "participation": m.participation} for m in self.modes],
                "nyquist": self.nyquist, "notes": list(self.notes)}


def compare_with_model(result: IdentificationResult, model, *, count: int = 6,
                       actuator: int = 0, min_share: float = 1e-4) -> Comparison:
    """The identified poles and DC gain beside ``model``'s first ``count`` modes and its
    static gain (``unit_gains``) from actuator ``actuator`` to its controlled output.

    Each identified complex pair is matched to the nearest (in frequency ratio, within a
    factor 1.5) of the model's modes that carry at least ``min_share`` of the output's
    static gain (a mode the actuator does not excite cannot be identified from its data);
    a model mode is used once. Real poles (quasi-static parts) are listed unmatched.
    """
    from ..mechanism import modal_table, unit_gains

    name, axis = model.spec.controlled_output
    static = float(unit_gains(model)[name][axis, actuator])
    modes = tuple(modal_table(model, count=min(count, model.ndof), actuator=actuator))
    allm = modal_table(model, count=model.ndof, actuator=actuator)
    cands = [m for m in allm if abs(m.participation) >= min_share]
    notes = []
    out_name = f"{name}.{AXES[axis]}"
    if result.output.get("name") not in (None, out_name):
        notes.append(f"the identified output is {result.output.get('name')}, the model's "
                     f"controlled output is {out_name}")
    nyq = result.nyquist
    pairs = [(i, p) for i, p in enumerate(result.poles)]
    scored = sorted(((abs(math.log(p.frequency / m.frequency)), i, j)
                     for i, p in pairs for j, m in enumerate(cands) if p.is_pair),
                    key=lambda t: t[0])
    match, used = {}, set()
    for d, i, j in scored:
        if i in match or j in used or d > math.log(1.5):
            continue
        match[i] = cands[j]
        used.add(j)
    rows = []
    for i, p in pairs:
        m = match.get(i)
        if m is None:
            rows.append(ComparisonRow(p, None, None, None, False))
        else:
            rows.append(ComparisonRow(p, m, p.frequency / m.frequency - 1.0,
                                      p.damping_ratio / m.damping_ratio - 1.0
                                      if m.damping_ratio > 0 else None, m.frequency > nyq))
    fs = 2 * nyq
    for r in rows:                      # an unplaced alias: what the data do tell
        if r.mode is not None or not r.identified.is_pair:
            continue
        q = r.identified
        for m in cands:
            if m.frequency <= nyq or any(rr.mode is m for rr in rows):
                continue
            fd = m.frequency * math.sqrt(max(1.0 - m.damping_ratio ** 2, 0.0))
            fa = abs(fd - round(fd / fs) * fs)
            sig_m = m.damping_ratio * 2 * math.pi * m.frequency
            if abs(q.s.imag / (2 * math.pi) - fa) < 0.05 * fs and 0.5 < -q.s.real / sig_m < 2:
                notes.append(
                    f"the pole at {q.frequency:.6g} Hz is the alias of model mode {m.number} "
                    f"({m.frequency:.6g} Hz, above the Nyquist frequency {nyq:g} Hz): damped "
                    f"frequency {q.s.imag / (2 * math.pi):.6g} Hz vs {fa:.6g} Hz, decay rate "
                    f"zeta w {-q.s.real:.6g} 1/s vs {sig_m:.6g} 1/s "
                    f"({100 * (-q.s.real / sig_m - 1):+.3f} %); give a frequency hint to "
                    "place it")
                break
    for m in cands:
        if m.frequency > nyq and abs(m.participation) >= 0.01 and all(
                r.mode is not m for r in rows):
            fd = m.frequency * math.sqrt(max(1.0 - m.damping_ratio ** 2, 0.0))
            f_alias = abs(fd - round(fd / fs) * fs)
            notes.append(f"model mode {m.number} ({m.frequency:.6g} Hz, "
                         f"{100 * m.participation:.4g} % of the gain) is above the Nyquist "
                         f"frequency {nyq:g} Hz; sampled, it rings at {f_alias:.6g} Hz")
    dc = float(result.dc_gain)
    return Comparison(tuple(rows), dc, static, dc / static - 1.0 if static else math.nan,
                      modes, nyq, model.spec.name, out_name, tuple(notes))


# ============================================================================================
# YAML


def save_identified(result: IdentificationResult, path, header: str | None = None) -> Path:
    """Write ``result`` as YAML (the fields of :meth:`IdentificationResult.to_dict`), with
    ``header`` as a comment block on top."""
    import yaml

    class Dumper(yaml.SafeDumper):
        pass

    def lists(dumper, data):       # numbers on one line, mappings as blocks
        flat = all(not isinstance(v, (list, dict)) for v in data)
        return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flat)

    Dumper.add_representer(list, lists)
    path = Path(path)
    text = yaml.dump(result.to_dict(), Dumper=Dumper, sort_keys=False,
                     default_flow_style=False, width=100, allow_unicode=True)
    head = ""
    if header:
        head = "".join(f"# {line}".rstrip() + "\n" for line in header.splitlines())
    try:
        path.write_text(head + text, encoding="utf-8")
    except OSError as exc:
        raise InputError([f"cannot write the file: {exc.strerror or exc}"], where=str(path)) \
            from None
    return path


_TOP = ("format", "version", "input", "output", "units", "order", "numerator", "denominator",
        "dc_gain", "poles", "fit", "method", "sampling_period", "provenance", "notes")


def _numbers(p: Problems, key: str, value, nonempty=True):
    if not isinstance(value, list) or (nonempty and not value):
        p.add(key, f"must be a non-empty list of numbers, got {value!r}")
        return None
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            p.add(f"{key}[{i}]", f"must be a finite number, got {v!r}")
            return None
        out.append(float(v))
    return np.array(out)


def _number(p: Problems, key: str, value, positive=False, allow_none=False):
    if value is None and allow_none:
        return None
    return number(p, key, value, positive=positive)


def load_identified(path) -> IdentificationResult:
    """Read a file written by :func:`save_identified`; every problem is named by its field
    (``denominator[0]: must be nonzero``, ``poles[1]: ... is not a root of the
    denominator``) and raised together as one :class:`InputError`."""
    import control

    where = str(path)
    doc, _ = read_yaml(path)
    p = Problems(where)
    if not isinstance(doc, dict):
        p.add("", "must be a mapping of fields (an identified transfer function)")
        p.raise_if_any()
    for k in doc:
        if k not in _TOP:
            p.add(str(k), f"is not a field (fields: {', '.join(_TOP)})")
    if doc.get("format") != FORMAT:
        p.add("format", f"must be {FORMAT!r}, got {doc.get('format')!r}")
    if doc.get("version") != VERSION:
        p.add("version", f"must be {VERSION}, got {doc.get('version')!r}")
    inp, out = doc.get("input"), doc.get("output")
    if not isinstance(inp, dict) or inp.get("unit") != "N":
        p.add("input.unit", f"must be N (force), got "
                            f"{inp.get('unit') if isinstance(inp, dict) else inp!r}")
    if not isinstance(out, dict) or out.get("unit") not in ("m", "rad"):
        p.add("output.unit", f"must be m or rad, got "
                             f"{out.get('unit') if isinstance(out, dict) else out!r}")
    num = _numbers(p, "numerator", doc.get("numerator"))
    den = _numbers(p, "denominator", doc.get("denominator"))
    order = doc.get("order")
    if isinstance(order, bool) or not isinstance(order, int) or not 1 <= order <= 8:
        p.add("order", f"must be a whole number of poles from 1 to 8, got {order!r}")
        order = None
    if den is not None:
        if den[0] == 0:
            p.add("denominator[0]", "must be nonzero (the leading coefficient)")
            den = None
        elif order is not None and den.size - 1 != order:
            p.add("order", f"is {order} but the denominator has degree {den.size - 1}")
    if num is not None and den is not None and num.size > den.size:
        p.add("numerator", f"has degree {num.size - 1} > the denominator's {den.size - 1} "
                           "(improper)")
        num = None
    dc = _number(p, "dc_gain", doc.get("dc_gain"))
    if dc is not None and num is not None and den is not None:
        if den[-1] == 0:
            p.add("denominator", "has a pole at s = 0 (no finite DC gain)")
        else:
            g = num[-1] / den[-1]
            if abs(g - dc) > 1e-6 * max(abs(g), abs(dc), 1e-300):
                p.add("dc_gain", f"{dc!r} does not match numerator/denominator at s = 0 ({g!r})")
    dtv = _number(p, "sampling_period", doc.get("sampling_period"), positive=True)
    poles = []
    raw = doc.get("poles")
    roots = np.roots(den) if den is not None else None
    if not isinstance(raw, list) or not raw:
        p.add("poles", "must be a non-empty list of {frequency, damping_ratio, real, imag}")
    else:
        count = 0
        for i, item in enumerate(raw):
            key = f"poles[{i}]"
            if not isinstance(item, dict):
                p.add(key, "must be a mapping {frequency, damping_ratio, real, imag}")
                continue
            vals = {k: _number(p, f"{key}.{k}", item.get(k))
                    for k in ("frequency", "damping_ratio", "real", "imag")}
            if any(v is None for v in vals.values()):
                continue
            s = complex(vals["real"], vals["imag"])
            ref = Pole.of(s)
            if abs(ref.frequency - vals["frequency"]) > 1e-9 * max(ref.frequency, 1e-300) or \
                    abs(ref.damping_ratio - vals["damping_ratio"]) > 1e-9:
                p.add(key, f"frequency {vals['frequency']!r} Hz / damping_ratio "
                           f"{vals['damping_ratio']!r} do not match s = {s} "
                           f"({ref.frequency!r} Hz, {ref.damping_ratio!r})")
            if roots is not None:
                dist = np.abs(roots - s).min()
                if dist > 1e-6 * max(abs(s), 1.0):
                    p.add(key, f"s = {s} is not a root of the denominator (nearest root "
                               f"{roots[np.argmin(np.abs(roots - s))]})")
            if vals["imag"] < 0:
                p.add(f"{key}.imag", "must be >= 0 (a pair is listed by its upper pole)")
            count += 2 if vals["imag"] > 0 else 1
            poles.append(Pole.of(s))
        if order is not None and poles and count != order:
            p.add("poles", f"list {count} pole(s) (pairs count twice), the order is {order}")
    fit = doc.get("fit")
    vn = en = None
    if not isinstance(fit, dict):
        p.add("fit", "must be a mapping {validation_nrmse_percent, estimation_nrmse_percent, "
                     "validation, ...}")
        fit = {}
    else:
        vn = _number(p, "fit.validation_nrmse_percent", fit.get("validation_nrmse_percent"),
                     allow_none=True)
        en = _number(p, "fit.estimation_nrmse_percent", fit.get("estimation_nrmse_percent"))
    prov = doc.get("provenance")
    if not isinstance(prov, dict):
        p.add("provenance", "must be a mapping (mechanism, experiment, sampling period, date)")
    method = doc.get("method")
    if not isinstance(method, str) or not method:
        p.add("method", f"must be a text, got {method!r}")
    p.raise_if_any()
    modal = _modal_from(num, den, poles)
    if modal is None:
        raise InputError(["poles: repeated poles cannot be simulated from this file"],
                         where=where)
    pf = Fit(vn, en if en is not None else float("nan"), str(fit.get("validation", "")),
             int(fit.get("estimation_samples", 0) or 0),
             int(fit.get("validation_samples", 0) or 0))
    return IdentificationResult(control.tf(num, den), int(order), float(dc),
                                tuple(sorted(poles, key=lambda q: (q.frequency,
                                                                   q.damping_ratio))),
                                pf, method, float(dtv), dict(inp), dict(out), dict(prov),
                                tuple(str(n) for n in (doc.get("notes") or [])), None, None,
                                modal)


def _modal_from(num, den, poles) -> _Modal | None:
    """The modal form (pairs, real poles, d) of num/den at its listed poles (residues)."""
    num = num / den[0]
    den = den / den[0]
    d = 0.0
    if num.size == den.size:
        d = float(num[0])
        num = np.polysub(num, d * den)
    dden = np.polyder(den)
    pairs, reals = [], []
    for q in poles:
        s = q.s
        dv = np.polyval(dden, s)
        if abs(dv) < 1e-12 * max(abs(np.polyval(np.abs(dden), abs(s))), 1e-300):
            return None
        r = np.polyval(num, s) / dv
        if s.imag > 0:
            w = abs(s)
            pairs.append((w, -s.real / w, float(-2.0 * (r * np.conj(s)).real / (w * w)),
                          float(2.0 * r.real / w)))
        else:
            a = -s.real
            reals.append((a, float(r.real / a)))
    return _Modal(tuple(pairs), tuple(reals), d)
