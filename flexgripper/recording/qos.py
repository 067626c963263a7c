"""QoS as the recording stores it: the profiles a Jazzy publisher offers (the presets our
topics use) and the check of a profile given as a name, a dict or a list, in rosbag2's
YAML keys."""

from __future__ import annotations

from collections.abc import Mapping

from ..errors import InputError, Problems

__all__ = ["QOS_PRESETS", "qos_profiles"]

# rmw's RMW_DURATION_INFINITE, as the ROS graph reports a publisher's unset durations.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

# QoS as a Jazzy publisher offers it (keys and order of rosbag2_storage's YAML encoding).
QOS_PRESETS = {
    # rclpy's default QoSProfile(depth=10): commands, setpoints, joint states (reliable by
    # ROS convention: joint_state_broadcaster), diagnostics.
    "reliable": {"history": "keep_last", "depth": 10, "reliability": "reliable",
                 "durability": "volatile", "deadline": _INFINITE, "lifespan": _INFINITE,
                 "liveliness": "automatic", "liveliness_lease_duration": _INFINITE,
                 "avoid_ros_namespace_conventions": False},
    # rclpy's qos_profile_sensor_data: high-rate state where the newest sample matters.
    "sensor_data": {"history": "keep_last", "depth": 5, "reliability": "best_effort",
                    "durability": "volatile", "deadline": _INFINITE, "lifespan": _INFINITE,
                    "liveliness": "automatic", "liveliness_lease_duration": _INFINITE,
                    "avoid_ros_namespace_conventions": False},
    # transient local (robot_description's QoS): the last message is kept for late joiners.
    "latched": {"history": "keep_last", "depth": 1, "reliability": "reliable",
                "durability": "transient_local", "deadline": _INFINITE, "lifespan": _INFINITE,
                "liveliness": "automatic", "liveliness_lease_duration": _INFINITE,
                "avoid_ros_namespace_conventions": False},
}

# Policy names rmw (qos_string_conversions.c) and rosbag2 (version 9) use.
_POLICIES = {
    "history": ("keep_last", "keep_all", "system_default", "unknown"),
    "reliability": ("reliable", "best_effort", "system_default", "best_available", "unknown"),
    "durability": ("volatile", "transient_local", "system_default", "best_available",
                   "unknown"),
    "liveliness": ("automatic", "manual_by_topic", "system_default", "best_available",
                   "unknown"),
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


def qos_profiles(qos, where: str = "qos") -> list[dict]:
    """Offered QoS profiles from a preset name, one profile dict, or a list of them.

    A dict may give any subset of the keys of :data:`QOS_PRESETS` entries; the rest come from
    ``"reliable"``. Durations are ``{"sec": s, "nsec": ns}``.
    """
    if isinstance(qos, str):
        if qos not in QOS_PRESETS:
            raise InputError(f"unknown QoS preset {qos!r}; use one of "
                             f"{', '.join(QOS_PRESETS)} or a dict", where=where)
        return [dict(QOS_PRESETS[qos])]
    items = [qos] if isinstance(qos, Mapping) else qos
    if not isinstance(items, (list, tuple)) or not items:
        raise InputError("must be a preset name, a QoS dict or a non-empty list of them",
                         where=where)
    problems = Problems()
    out = []
    for i, item in enumerate(items):
        path = f"{where}[{i}]" if len(items) > 1 or not isinstance(qos, Mapping) else where
        if not isinstance(item, Mapping):
            problems.add(path, "must be a dict")
            continue
        profile = dict(QOS_PRESETS["reliable"])
        for key, value in item.items():
            if key not in profile:
                problems.add(f"{path}.{key}", f"unknown QoS key (keys: {', '.join(profile)})")
            elif key in _POLICIES and value not in _POLICIES[key]:
                problems.add(f"{path}.{key}", f"must be one of {', '.join(_POLICIES[key])}, "
                                              f"got {value!r}")
            elif key == "depth" and not (isinstance(value, int) and 0 <= value < 2**31):
                problems.add(f"{path}.depth", f"must be an integer >= 0, got {value!r}")
            elif key in _DURATIONS and not (
                    isinstance(value, Mapping) and set(value) == {"sec", "nsec"}
                    and all(isinstance(v, int) and v >= 0 for v in value.values())):
                problems.add(f"{path}.{key}", "must be {sec: int >= 0, nsec: int >= 0}, "
                                              f"got {value!r}")
            elif key == "avoid_ros_namespace_conventions" and not isinstance(value, bool):
                problems.add(f"{path}.{key}", f"must be true or false, got {value!r}")
            else:
                profile[key] = dict(value) if key in _DURATIONS else value
        out.append(profile)
    problems.raise_if_any()
    return out
