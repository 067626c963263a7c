"""Grasp metrics of a recording: from its ``contact_<jaw>`` wrenches (geometry_msgs/
WrenchStamped, the force on the object from each jaw) in one streaming pass.

The grip force is the mean over the jaws of each wrench's force magnitude, at each sample
stamp. The grip's level is the median of the second half of the longest contact (its hold,
less the last twentieth: the release; or up to the first ``object_pull``), so no goal
needs to be recorded. Reported: the first touch, the impact peak (the largest
force before the grip first reaches 90 % of its level), the overshoot past the level after
that, the 2 % settling time from the first touch, the level and its spread, and the
contacts made and lost.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GraspMetrics", "is_contact_topic"]

#: samples kept to find the hold (at 1 kHz, 10 minutes of contact)
MAX_SAMPLES = 600_000


def is_contact_topic(name: str, type_name: str) -> bool:
    return (name.rsplit("/", 1)[-1].startswith("contact_")
            and type_name == "geometry_msgs/msg/WrenchStamped")


class GraspMetrics:
    """Takes each contact wrench (``add``); ``report`` gives the grasp figures."""

    def __init__(self):
        self._latest: dict = {}          # jaw topic -> (stamp ns, |F|)
        self._t, self._f = [], []
        self.jaws: set = set()
        self.touches = self.partings = 0
        self._touching = False
        self.dropped = 0
        self.pulled_at = None            # sample index of the first pull on the object

    def add(self, topic: str, msg) -> None:
        f = msg.wrench.force
        stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        mag = math.hypot(f.x, f.y)
        self.jaws.add(topic)
        self._latest[topic] = (stamp, mag)
        if len(self._latest) == len(self.jaws) and \
                len({s for s, _ in self._latest.values()}) == 1:
            F = sum(m for _, m in self._latest.values()) / len(self._latest)
            if len(self._t) < MAX_SAMPLES:
                self._t.append(stamp * 1e-9)
                self._f.append(F)
            else:
                self.dropped += 1
            touching = F > 0.0
            if touching and not self._touching:
                self.touches += 1
            if self._touching and not touching:
                self.partings += 1
            self._touching = touching

    def pull(self, msg) -> None:
        """An ``object_pull`` message: the hold ends at the first pull."""
        f = msg.wrench.force
        if (f.x or f.y) and self.pulled_at is None and self._t:
            self.pulled_at = len(self._t)

    def report(self) -> dict | None:
        if not self._t:
            return None
        t, F = np.asarray(self._t), np.asarray(self._f)
        on = F > 0
        if not on.any():
            return {"contact": False, "jaws": sorted(self.jaws)}
        # the longest run of contact holds the grip
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
        runs = edges.reshape(-1, 2)
        a, b = max(runs, key=lambda r: r[1] - r[0])
        end = b - max(1, (b - a) // 20)         # the release's last twentieth left out
        if self.pulled_at is not None and a < self.pulled_at < end:
            end = self.pulled_at                 # the hold ends where the pull begins
        hold = F[a + (b - a) // 2:end]
        if not hold.size:
            hold = F[a:b]
        level = float(np.median(hold))
        first = int(np.flatnonzero(on)[0])
        reach = first + int(np.argmax(F[first:b] >= 0.9 * level))
        after = F[reach:end]
        outside = np.flatnonzero(np.abs(F[first:end] - level) > 0.02 * level)
        settle = float(t[min(first + outside[-1] + 1, end - 1)] - t[first]) \
            if outside.size else 0.0
        out = {"contact": True, "jaws": sorted(self.jaws), "first_touch": float(t[first]),
               "impact_peak": float(F[first:reach + 1].max()),
               "grip_force": level,
               "grip_force_spread": float(hold.max() - hold.min()),
               "overshoot": max(0.0, float(after.max() - level) / level) if after.size
               else 0.0,
               "settling": float(settle), "contacts_made": self.touches,
               "contacts_lost": self.partings, "held_for": float(t[b - 1] - t[a])}
        if self.dropped:
            out["note"] = (f"{self.dropped} contact samples past {MAX_SAMPLES} were left "
                           f"out of the figures")
        return out
