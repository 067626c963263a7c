"""A stretch of the in-process run's samples kept as numbers, recorded at once.

Why: between two events of the bus that are not samples (a marker, a diagnostics report, a
setpoint), a sample's messages only go to the bag, and the bag keeps them as values until
its chunk is full (flexgripper.recording.mcapstream). Putting each sample's five rows
together costs microseconds a sample in Python; kept here as the numbers they are made of
(stamp, the sample's values, the sensors' readings, the command that answered) they become
the bag's rows of the whole stretch in a few numpy passes, before the bus runs anything
else. Each row's numbers are those :func:`flexgripper.nodes.samples.sample_rows` makes,
bit for bit (the same additions; the quaternions by math's sin and cos, one by one), and
the bag is the message path's to the byte (test_standalone_tick).
"""

from __future__ import annotations

import math
from array import array

import numpy as np

__all__ = ["SampleLedger"]


class SampleLedger:
    """The samples of a stretch, kept by :meth:`keep`, recorded by :meth:`flush` (on the
    bag's block writer ``write``, of the topics' messages in a sample's order, the
    command's last), their messages counted on the bus as published."""

    def __init__(self, run, topics: list, cmd: str | None, write, heads):
        dev = run.device
        self.n_values, self.n_joints = 3 * len(dev.names) + 3, len(dev.names)
        self.rest_xy, self.measured, self.n_act = dev.rest_xy, dev.measured, dev.n_act
        self.write, (self.strain_head, self.cmd_head) = write, heads
        self.published = run.bus.published
        self.names = [run.sim_node.resolve(t) for t in topics]
        self.cmd = run.sim_node.resolve(cmd) if cmd else None
        self.strain = "strain" in topics
        self.stamps: list = []              # each sample's stamp [ns] (its log time)
        self.values, self.readings = array("d"), array("d")
        self.strains, self.commands = array("d"), array("d")
        self.answered: list = []            # the samples a command answered (index)
        self.recorded = 0                   # samples recorded through here so far

    def keep(self, stamp: int, values, d: float, strain) -> None:
        self.stamps.append(stamp)
        self.values.extend(values)
        self.readings.append(d)
        if strain is not None:
            self.strains.extend(strain)

    def answer(self, values) -> None:
        """The newest sample's answering command (its values)."""
        self.answered.append(len(self.stamps) - 1)
        self.commands.extend(values)

    def __len__(self) -> int:
        return len(self.stamps)

    def flush(self) -> None:
        """Record the kept samples (and their commands), in order; the ledger empties."""
        n = len(self.stamps)
        if not n:
            return
        stamps, answered = np.array(self.stamps, dtype=np.int64), self.answered
        try:
            rows = self._rows(stamps)
            base = len(rows) - (self.cmd is not None)
            per = np.full(n, base, dtype=np.int64)
            per[answered] += 1
            first = np.cumsum(per) - per                # each sample's first message
            kinds = np.empty(int(per.sum()), dtype=np.intp)
            for e in range(base):
                kinds[first + e] = e
            if self.cmd is not None:
                kinds[first[answered] + base] = base
            self.write(kinds, np.repeat(stamps, per), rows)
        finally:
            self.recorded += n
            self._count(n, len(answered))
            self.stamps, self.answered = [], []
            for buf in (self.values, self.readings, self.strains, self.commands):
                del buf[:]

    def _count(self, n: int, answered: int) -> None:
        published = self.published
        for t in self.names:
            published[t] = published.get(t, 0) + n
        if answered:
            published[self.cmd] = published.get(self.cmd, 0) + answered

    def _rows(self, stamps) -> list:
        """The stretch's rows, per topic: joint_states, point_c, point_c_measured (strain)
        (and the commands)."""
        n, nj = stamps.size, self.n_joints
        sec, nanosec = np.divmod(stamps, 1_000_000_000)
        head = np.column_stack([sec, nanosec]).astype(np.float64)
        v = np.frombuffer(self.values, dtype=np.float64).reshape(n, self.n_values)
        zeros = np.zeros((n, 3))
        x0, y0 = self.rest_xy
        px, py = x0 + v[:, 3 * nj], y0 + v[:, 3 * nj + 1]
        qz, qw = _half_angle(v[:, 3 * nj + 2])
        rows = [np.hstack([head, v[:, :3 * nj]]),
                np.column_stack([head, px, py, zeros, qz, qw]),
                np.column_stack([head, *self._measured_pose(n)])]
        if self.strain:
            s = np.frombuffer(self.strains, dtype=np.float64).reshape(n, -1)
            rows.append(np.hstack([np.tile(self.strain_head, (n, 1)), s]))
        if self.cmd is not None:
            c = np.frombuffer(self.commands, dtype=np.float64).reshape(-1, self.n_act)
            rows.append(np.hstack([np.tile(self.cmd_head, (c.shape[0], 1)), c]))
        return rows

    def _measured_pose(self, n: int) -> list:
        """x, y, z, qx, qy, qz, qw of point_c_measured (Measurements.pose, per reading)."""
        d = np.frombuffer(self.readings, dtype=np.float64)
        x0, y0 = self.rest_xy
        axis = self.measured.axis
        x = x0 + d if axis == 0 else np.full(n, x0)
        y = y0 + d if axis == 1 else np.full(n, y0)
        qz, qw = _half_angle(d if axis == 2 else np.zeros(n))
        z = np.zeros(n)
        return [x, y, z, z, z, qz, qw]


def _half_angle(theta) -> tuple:
    """(sin, cos) of theta / 2 per element, by math's functions (numpy's may differ in the
    last bit)."""
    half = (0.5 * np.asarray(theta, dtype=np.float64)).tolist()
    n = len(half)
    return (np.fromiter(map(math.sin, half), np.float64, n),
            np.fromiter(map(math.cos, half), np.float64, n))
