"""Identification data from a recording: :func:`load_recording` puts the force commands and
point C of an MCAP recording (a bag folder or an .mcap file) on the uniform grid of
:class:`~flexgripper.control.experiments.ExperimentData` (clock, slots, gaps, zero-order
hold of the commands, rest position), with the recording's files and their SHA-256 in the
provenance; :func:`recorded_spec` reads the mechanism stored in its run metadata.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..mechanism.description import AXES
from ..nodes import diag
from ..nodes.pose import axis_value
from ..recording.description import recorded_parameters
from ..recording.timeline import Timeline, build_timeline
from .experiments import _AXIS_UNIT, ExperimentData, _sha256_text
from .identified import UNNAMED_INPUT
from .ongrid import OnGrid, on_grid, unplaced_note

__all__ = ["load_recording", "read_recording", "on_grid", "Recorded", "OnGrid",
           "recorded_spec", "unplaced_note"]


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
_VOLTAGE_TOPIC = "/gripper/voltage_command"      # a device of piezo stacks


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
    - Resets: each reset of the device its diagnostics place (the newest sample before it)
      starts a stretch from rest (``rest_starts``); from there the force is 0 until a
      command sent after the reset takes over (:mod:`.ongrid`).
    """
    from ..recording import BagReader

    reader = BagReader(path)
    rec = read_recording(reader, force_topic=force_topic, point_topic=point_topic,
                         actuator=actuator, axis=axis, where=str(path))
    g = on_grid(rec, dt, rest_force)
    prov = _provenance(rec, g, reader)
    meta = rec.run_metadata
    g = _driven(rec, g, meta, prov)
    if g.leads:              # (as the device held them: through its driver)
        prov["grid"]["rest_leads"] = [[s, [list(x) for x in held]]
                                      for s, held in sorted(g.leads.items())]
    sensor = _sensor(rec, meta)
    if sensor is not None:
        prov["sensor"] = {"bandwidth": sensor[0], "latency": sensor[1], "note":
                          "the displacement sensor's response is part of the fit's model"}
    return ExperimentData(g.t, g.u, g.y, g.grid.dt, g.rest, rec.act_name, rec.out_name,
                          _AXIS_UNIT[rec.axis], prov, sensor, g.origin_samples,
                          _unit(rec), g.starts, g.stamps)


def _driven(rec: Recorded, g: OnGrid, meta: dict | None, prov: dict) -> OnGrid:
    """The force as the device held it: each command within the actuator's limits (the
    device saturates it there, whatever its actuators); when the run metadata say they
    were modelled, also on the driver's DAC levels and acting its latency later (by whole
    samples; a fraction of one is noted). Without a mechanism, forces too large to fit
    are refused."""
    import dataclasses

    from ..actuation import Driver, DriverSpec

    if rec.spec is None:
        _check_magnitude(rec, g.grid.n)
        return g
    a = next((a for a in rec.spec.actuators if a.name == rec.act_name),
             rec.spec.actuators[0])
    lo, hi = a.force_min, a.force_max
    beyond = int(np.count_nonzero((rec.force < lo) | (rec.force > hi)))
    unit = _unit(rec)
    if beyond:
        prov["saturation"] = (f"{beyond} command(s) on {rec.topics['force']} beyond the "
                              f"actuator's limits [{lo:g}, {hi:g}] {unit}: taken as the "
                              f"device applied them, saturated")
        prov["notes"].append(prov["saturation"])
    modelled = recorded_parameters(meta).get("actuators", "ideal") != "ideal"
    spec = rec.spec.driver or DriverSpec()
    q = Driver([(lo, hi)], spec).counts[0] if modelled else 0.0

    def level(x):              # as the device holds a force: saturated, on the DAC's levels
        x = np.clip(x, lo, hi)
        return lo + np.round((x - lo) / q) * q if q else x

    u = level(g.u)
    leads = {s: [(t, float(level(f))) for t, f in held] for s, held in (g.leads or {}).items()}
    if not modelled:
        return dataclasses.replace(g, u=u, leads=leads)
    shift = spec.latency / g.grid.dt
    n = int(round(shift))
    if n:
        leads = {}              # (a latency of whole samples: they act from later slots)
        u = np.concatenate([np.full(n, u[0]), u[:-n]])
        for s in g.starts:      # a reset empties the driver's queue: no force until the
            u[s:s + n] = 0.0    # first command after it comes through
    prov["driver"] = {**spec.to_dict(), "note": "the force as the driver held it" + (
        "" if spec.bandwidth is None else "; its lag to each level is the plant's")}
    if abs(shift - n) > 1e-6:
        prov["notes"].append(f"the driver's latency ({spec.latency:g} s) is not a whole "
                             f"number of samples: the force is placed {n} sample(s) late")
    return dataclasses.replace(g, u=u, leads=leads)


def _unit(rec: Recorded) -> str:
    """The commands' unit: V on a stack's voltage_command, else N."""
    return "V" if rec.topics["force"].endswith("/voltage_command") else "N"


def _check_magnitude(rec: Recorded, n: int) -> None:
    """Refuse a command whose force's square, summed over the record's n samples, would
    pass a float's range (the least squares could not be formed): without the mechanism
    the actuator's limits, where the device saturates it, are not known."""
    bound = math.sqrt(np.finfo(float).max / max(1, n)) / 4
    big = np.flatnonzero(np.abs(rec.force) > bound)
    if big.size:
        j = int(big[0])
        unit = _unit(rec)
        raise InputError([f"{rec.topics['force']}: the command logged at "
                          f"{int(rec.timeline.command_log_ns[j])} ns asks for "
                          f"{rec.force[j]:g} {unit} ({big.size} command(s) beyond "
                          f"{bound:.3g} {unit}): "
                          f"too large to identify from, and the recording holds no "
                          f"mechanism in its run metadata to say the actuator's limits "
                          f"the device saturated it to"], where=rec.where)


def _sensor(rec: Recorded, meta: dict | None):
    """(bandwidth [Hz], latency [samples]) of the displacement sensor when point C was read
    from ``point_c_measured`` of a device whose sensors were modelled (run metadata)."""
    if not rec.topics["point"].endswith("point_c_measured") or rec.spec is None:
        return None
    if recorded_parameters(meta).get("sensors", "modelled") == "ideal":
        return None
    from ..sensing import SensorsSpec

    d = (rec.spec.sensors or SensorsSpec()).displacement
    return float(d.bandwidth), int(d.latency)


@dataclass(frozen=True)
class Recorded:
    """What identification reads of a recording: its timeline (file order) and the values
    on it -- the force of each finite command [N] and point C along the axis [m or rad]."""

    where: str
    timeline: Timeline
    force: np.ndarray            # [N] per command of the timeline
    command_stamp_ns: np.ndarray | None   # header stamps of stamped commands (JointState)
    y: np.ndarray                # per sample of the timeline
    topics: dict                 # force, point, axis
    act_name: str
    out_name: str
    spec: object                 # MechanismSpec or None
    run_metadata: dict | None    # the recording's (its summary's), read once
    refused: int                 # non-finite commands (the device keeps the last)
    damage: list
    lost: dict
    #: the device's resets its diagnostics tell: (stamp [ns] of the newest sample before
    #: each, None when the report does not say; the commands and the point-C samples before
    #: the report in the file)
    resets: list = field(default_factory=list)
    #: per command of ``force``, the point-C samples before it in the file
    command_after: np.ndarray | None = None

    @property
    def axis(self) -> str:
        return self.topics["axis"]


def read_recording(reader, *, force_topic: str = _FORCE_TOPIC,
                   point_topic: str = _POINT_TOPIC, actuator: int = 0,
                   axis: str | None = None, setpoint_topic: str | None = None,
                   where: str | None = None) -> Recorded:
    """The timeline and values of a recording (a BagReader) as :func:`load_recording` takes
    them; ``setpoint_topic``: also date its setpoints."""
    where = str(reader.path) if where is None else where
    summary = reader.summary()
    ft, pt = _topics(summary, force_topic, point_topic, where)
    spec, _ = recorded_spec(summary.run_metadata, where)
    act_name, controlled, axis = _names(spec, actuator, axis)
    dg = pt.rsplit("/", 1)[0] + "/diagnostics"     # the device's, beside its point C
    dg = dg if dg in summary.topics and summary.topics[dg].count else None
    read = _read(reader, ft, pt, setpoint_topic, dg, actuator, act_name, axis, where)
    timeline = build_timeline(read.events, summary.start_ns or 0, pt, where)
    counts = {ft: len(read.force) + read.refused, pt: len(read.y)}
    lost = {t: summary.topics[t].count - n for t, n in counts.items()
            if summary.topics[t].count > n}
    damage = list(reader.problems) + [
        f"{t}: {n} of {summary.topics[t].count} message(s) lost in corrupt chunks"
        for t, n in lost.items()]
    stamps = (np.asarray(read.stamps, np.int64) if len(read.stamps) == len(read.force)
              else None)
    out_name = f"{controlled[0] if controlled else 'C'}.{axis}"
    return Recorded(where, timeline, np.asarray(read.force, float), stamps,
                    np.asarray(read.y, float), {"force": ft, "point": pt, "axis": axis},
                    act_name, out_name, spec, summary.run_metadata, read.refused, damage,
                    lost, read.resets, np.asarray(read.after, np.int64))


def _topics(summary, force_topic: str, point_topic: str, where: str) -> tuple[str, str]:
    """(force topic, point topic); the stamped commands when the plain ones are absent."""
    if force_topic == _FORCE_TOPIC and not any(
            t.endswith("/force_command") and summary.topics[t].count for t in summary.topics):
        for other in (_STAMPED_TOPIC, _VOLTAGE_TOPIC):
            try:                    # stamped (lockstep, ros2_control), or a stack's volts
                force_topic = _pick_topic(summary.topics, other, other, where)
                if summary.topics[force_topic].count:
                    break
            except InputError:
                pass
    return (_pick_topic(summary.topics, force_topic, _FORCE_TOPIC, where),
            _pick_topic(summary.topics, point_topic, _POINT_TOPIC, where))


def _names(spec, actuator, axis) -> tuple[str, tuple | None, str]:
    """(actuator name, controlled output (point, axis) or None, axis), input checked."""
    controlled, act_name = None, UNNAMED_INPUT
    if spec is not None:
        if isinstance(actuator, (int, np.integer)) and 0 <= actuator < len(spec.actuators):
            act_name = spec.actuators[actuator].name
        controlled = (spec.controlled_output[0], AXES[spec.controlled_output[1]])
    if axis is None:
        axis = controlled[1] if controlled else "x"
    if axis not in AXES:
        raise InputError([f"axis: must be x, y or theta, got {axis!r}"])
    if isinstance(actuator, bool) or not isinstance(actuator, (int, np.integer)) or actuator < 0:
        raise InputError([f"actuator: must be an index >= 0, got {actuator!r}"])
    return act_name, controlled, axis


@dataclass
class _Read:
    events: list = field(default_factory=list)    # (kind, stamp, log, pub), file order
    force: list = field(default_factory=list)
    stamps: list = field(default_factory=list)
    y: list = field(default_factory=list)
    refused: int = 0
    resets: list = field(default_factory=list)
    reset_watch: diag.Resets = field(default_factory=diag.Resets)
    after: list = field(default_factory=list)     # per command: the samples before it


def _read(reader, ft, pt, st, dg, actuator, act_name, axis, where) -> _Read:
    """One pass over the recording's topics, in file order (the device-rate messages
    through the learnt layouts, recording.decoding)."""
    from ..recording.decoding import fast_decoders

    out, i_cmd, i_pt, col = _Read(), 0, 0, AXES.index(axis)
    for m in reader.messages([t for t in (ft, pt, st, dg) if t], fast=fast_decoders()):
        if m.topic == dg:
            _reset_of(out, m)
            continue
        if m.topic == pt:
            p = _pose_of(m, pt, i_pt, where)
            i_pt += 1
            out.y.append(axis_value(p.x, p.y, p.qz, p.qw, col))
            out.events.append(("sample", p.stamp_ns, m.log_time_ns, m.publish_time_ns))
        elif m.topic == ft:
            v, stamp = _force(m, i_cmd, ft, actuator, act_name, where)
            i_cmd += 1
            if not math.isfinite(v):
                out.refused += 1           # the device refuses it and keeps the last command
                continue
            out.force.append(v)
            out.after.append(len(out.y))
            if stamp is not None:
                out.stamps.append(stamp)
            out.events.append(("command", 0, m.log_time_ns, m.publish_time_ns))
        else:
            out.events.append(("setpoint", 0, m.log_time_ns, m.publish_time_ns))
    return out


def _reset_of(out: _Read, m) -> None:
    """A reset of the device its diagnostics report ``m`` tells (the device's stress
    status: the count of resets and the newest sample's stamp before the latest)."""
    for name, kv, _ in diag.read(m.msg):
        if diag.part(name) != diag.STRESS:
            continue
        new, stamp = out.reset_watch.new(kv)
        if new:
            out.resets.append((stamp, len(out.force), len(out.y)))


def _pose_of(m, pt: str, i: int, where: str):
    """Point C's sample ``m`` as plain values (recording.decoding.Pose)."""
    from ..recording.decoding import as_pose

    try:
        return as_pose(m.msg)
    except AttributeError:
        raise InputError([f"{pt}: message {i} is not a PoseStamped (type {m.type})"],
                         where=where) from None


def _force(m, i: int, ft: str, actuator: int, act_name: str, where: str) -> tuple:
    """(the actuator's force in command ``m``, its stamp [ns] or None): Float64MultiArray
    data, or a JointState's effort found by the actuator's name (and its stamp)."""
    from ..recording.decoding import command_values

    vals, names, stamp = command_values(m.msg)
    if vals is None:
        raise InputError([f"{ft}: message {i} is not a Float64MultiArray or a JointState "
                          f"(type {m.type})"], where=where)
    col = names.index(act_name) if act_name in names else actuator
    if len(vals) <= col:
        raise InputError([f"{ft}: message {i} (log time {m.log_time_ns} ns) has "
                          f"{len(vals)} value(s); actuator {actuator} needs "
                          f"{actuator + 1}"], where=where)
    return float(vals[col]), stamp


def _provenance(rec: Recorded, g: OnGrid, reader) -> dict:
    y, j = g.y, g.grid.jitter
    runs = _runs(np.isnan(y))
    notes = list(g.notes)
    prov = {"source": "recording", "recording": rec.where,
            "recording_files": [str(p) for p in reader.files],
            "recording_sha256": _file_sha256(reader.files),
            "truncated": bool(reader.truncated),
            "topics": dict(rec.topics), "clock": g.clock,
            "sampling_period": g.grid.dt,
            "grid": {"samples": int(g.grid.n), "missing": int(np.count_nonzero(np.isnan(y))),
                     "gaps": len(runs),
                     "longest_gap": max((b - a for a, b in runs), default=0),
                     "dropped_samples": int(np.count_nonzero(~g.grid.kept)),
                     "jitter_rms": float(np.sqrt(np.mean(j ** 2))) if j.size else 0.0,
                     "jitter_max": float(np.abs(j).max()) if j.size else 0.0,
                     "force_commands": int(rec.force.size), "origin": g.origin,
                     **({"rest_starts": list(g.starts), "resets": g.placed}
                        if g.starts else {}),
                     **({"unplaced_resets": g.unplaced} if g.unplaced else {})},
            "notes": notes, "damage": rec.damage, "lost_messages": rec.lost}
    if rec.spec is not None:
        prov["mechanism"] = rec.spec.name or "unknown"
        prov["mechanism_sha256"] = _sha256_text(rec.spec.source_text)
    if reader.truncated:
        notes.append(f"recording truncated: {reader.problem}")
    notes.extend(f"damaged: {d}" for d in rec.damage)
    return prov


def _runs(mask: np.ndarray) -> list:
    """(start, stop) of the runs of True in ``mask``."""
    if not mask.any():
        return []
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist()))
