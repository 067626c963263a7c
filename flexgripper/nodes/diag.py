"""diagnostic_msgs in the shape every node of ours publishes them, and read back.

One vocabulary for the writers (the device and the controller) and the readers (the
runner's log, the replay analysis): each status is named ``"<node>: <part>"``, its values
are key/string pairs; numbers are written as the shortest text that reads back to the
same float (Python's repr; whole numbers as integers: counters), flags as
``true``/``false``.
"""

from __future__ import annotations

import math

from ..msgs import time_from_ns

__all__ = ["status", "array", "read", "part", "number", "as_number", "flag",
           "STRESS", "ACTUATOR", "TIMING", "LOOP", "CONTACT", "GRASP", "SENSORS", "STRESS_RATIO",
           "PEAK_SINCE_RESET", "RESETS", "LAST_RESET", "stamp_text", "stamp_of_text", "Resets",
           "YIELDED", "REFUSED_COMMANDS", "SATURATION_EVENTS", "REAL_TIME_FACTOR", "OVERRUNS",
           "STEP_MODE", "LATE_COMMANDS", "STALE_COMMANDS", "STEPS", "MEAN_PERIOD",
           "MAX_PERIOD", "CPU_PER_STEP", "SIMULATED_TIME", "REFUSED_SETPOINTS", "FORCE",
           "SATURATED", "VOLTAGE", "EFFECTIVE_VOLTAGE", "STACK_OVERLOADS", "DISTURBANCES",
           "FLOOR_RMS_ACCELERATION", "FLOOR_PEAK_STRESS_RATIO", "TEMPERATURE_CHANGE",
           "THERMAL_OFFSET_X", "THERMAL_OFFSET_Y"]

# the parts of a status name "<node>: <part>"
STRESS, ACTUATOR, TIMING, LOOP = "stress", "actuator", "timing", "loop"
CONTACT, GRASP, SENSORS, DISTURBANCES = "contact", "grasp", "sensors", "disturbances"
# keys: per hinge "<hinge>" + STRESS_RATIO, per actuator "<actuator>" + FORCE, SATURATED
# (and a piezo stack's + VOLTAGE, EFFECTIVE_VOLTAGE; the device's STACK_OVERLOADS)
STRESS_RATIO = "_stress_ratio"
FORCE, SATURATED = "_force", "_saturated"
VOLTAGE, EFFECTIVE_VOLTAGE, STACK_OVERLOADS = "_voltage", "_effective_voltage", "stack_overloads"
# disturbances: the floor's RMS acceleration so far and its own peak stress ratio; the
# temperature change now and the controlled point's thermal offset (x, y)
FLOOR_RMS_ACCELERATION = "floor_rms_acceleration"
FLOOR_PEAK_STRESS_RATIO = "floor_peak_stress_ratio"
TEMPERATURE_CHANGE, THERMAL_OFFSET_X, THERMAL_OFFSET_Y = ("temperature_change",
                                                          "thermal_offset_x", "thermal_offset_y")
PEAK_SINCE_RESET, YIELDED = "peak_since_reset", "yielded"
# resets of the device, and the stamp [s] of the newest sample before the latest (the
# samples stamped after it start from rest), to the nanosecond (stamp_text)
RESETS, LAST_RESET = "resets", "last_reset"
REFUSED_COMMANDS, SATURATION_EVENTS = "refused_commands", "saturation_events"
REAL_TIME_FACTOR, OVERRUNS, STEP_MODE = "real_time_factor", "overruns", "step_mode"
LATE_COMMANDS, STALE_COMMANDS, STEPS = "late_commands", "stale_commands", "steps"
MEAN_PERIOD, MAX_PERIOD, CPU_PER_STEP = "mean_period", "max_period", "cpu_per_step"
SIMULATED_TIME, REFUSED_SETPOINTS = "simulated_time", "refused_setpoints"
# sensors: per channel "<channel>" + RESOLUTION (RMS at rest), + OUT_OF_RANGE (samples)
RESOLUTION, OUT_OF_RANGE, NOISE_SEED = "_resolution", "_out_of_range", "noise_seed"


def flag(value: bool) -> str:
    return "true" if value else "false"


def _text(value) -> str:
    if isinstance(value, str):
        return value
    f = float(value)
    return str(int(f)) if f.is_integer() and abs(f) < 2 ** 53 else repr(f)


def stamp_text(stamp_ns: int) -> str:
    """A stamp [ns] as seconds to the nanosecond ('12.000345000'): a float would lose the
    nanoseconds of a wall-clock stamp."""
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return f"{sec}.{nsec:09d}"


def stamp_of_text(text) -> int | None:
    """The stamp [ns] of :func:`stamp_text`'s text (None if it is none)."""
    sec, dot, frac = str(text).partition(".")
    if not (sec.isdigit() and dot and frac.isdigit() and len(frac) == 9):
        return None
    return int(sec) * 1_000_000_000 + int(frac)


class Resets:
    """A device's resets as its stress reports tell them, one report at a time (the
    analysis and identification both read them so)."""

    def __init__(self):
        self.count = 0
        self._last = None                 # (resets, last_reset) texts of the latest

    def new(self, values: dict) -> tuple[bool, int | None]:
        """(whether the stress status ``values`` tells a reset since the last report (or
        another run of the device), the stamp [ns] of the newest sample before it, None if
        the report does not say)."""
        key = (values.get(RESETS), values.get(LAST_RESET))
        if key[0] is None or key == self._last:
            return False, None
        self._last = key
        self.count += 1
        return True, stamp_of_text(key[1])


def status(msgs, name: str, level, message: str, hardware_id: str, values) -> object:
    """A DiagnosticStatus; ``values`` are (key, str | number) pairs."""
    st = msgs.DiagnosticStatus()
    st.level, st.name, st.message, st.hardware_id = level, name, message, hardware_id
    kvs = []
    for k, v in values:
        kv = msgs.KeyValue()
        kv.key, kv.value = k, _text(v)
        kvs.append(kv)
    st.values = kvs
    return st


def array(msgs, stamp_ns: int, statuses) -> object:
    arr = msgs.DiagnosticArray()
    time_from_ns(stamp_ns, out=arr.header.stamp)
    arr.status = list(statuses)
    return arr


def part(name: str) -> str:
    """``stress`` of ``gripper_sim: stress`` (any node's name before the colon)."""
    return name.rpartition(": ")[2]


def read(msg) -> list[tuple[str, dict[str, str], int]]:
    """(name, {key: value}, level) of each status of a DiagnosticArray (ours, rclpy's or a
    decoder's: a level as bytes or as an int)."""
    out = []
    for st in getattr(msg, "status", ()):
        level = st.level
        out.append((str(st.name), {str(kv.key): str(kv.value) for kv in st.values},
                    int(level[0]) if isinstance(level, (bytes, bytearray)) else int(level)))
    return out


def as_number(text) -> float:
    """A value's text as a number, NaN if it is none."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def number(values: dict, key: str) -> float:
    """The number under ``key``, NaN if it is missing or not a number."""
    return as_number(values.get(key))
