"""Identification data from a recording: :func:`load_recording` puts the force commands and
point C of an MCAP recording (a bag folder or an .mcap file) on the uniform grid of
:class:`~flexgripper.control.experiments.ExperimentData` (clock, slots, gaps, zero-order
hold of the commands, rest position), with the recording's files and their SHA-256 in the
provenance; :func:`recorded_spec` reads the mechanism stored in its run metadata.
"""

from __future__ import annotations

import hashlib
import math

import numpy as np

from ..errors import InputError
from ..validate import time_step
from ..mechanism.description import AXES
from ..nodes.pose import pose_axis
from .experiments import _AXIS_UNIT, ExperimentData, _sha256_text

__all__ = ["load_recording", "recorded_spec"]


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
        val = pose_axis(pose, AXES.index(axis))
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
        time_step(dt, "dt", "sampling period")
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
