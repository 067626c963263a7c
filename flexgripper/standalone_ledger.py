"""A stretch of the in-process run's samples kept as numbers, recorded and logged at once.

Why: between two events of the bus that are not samples (a marker, a diagnostics report, a
setpoint), a sample's messages only go to the bag, and the bag keeps them as values until
its chunk is full (flexgripper.recording.mcapstream); the run's log only appends them.
Putting each sample's five rows together, and logging each, costs microseconds a sample in
Python; kept here as the numbers they are made of (stamp, the sample's values, the sensors'
readings, the command that answered) they become the bag's rows of the whole stretch in a
few numpy passes before the bus runs anything else (:meth:`SampleLedger.flush`), and the
log's entries of thousands of samples at once (:meth:`SampleLedger.flush_log`: before the
log takes anything else, and at the end of every run). Each row's numbers are those
:func:`flexgripper.nodes.samples.sample_rows` makes, bit for bit (the same additions; the
quaternions by math's sin and cos, one by one), and the bag and the log are the message
path's to the bit (test_standalone_tick).
"""

from __future__ import annotations

import math
from array import array

import numpy as np

__all__ = ["SampleLedger"]

LOG_STRETCH = 4096          # samples the log's part holds before it logs them


class SampleLedger:
    """The samples of a stretch, kept by :meth:`sample` (and :meth:`command`): recorded by
    :meth:`flush` on the bag's block writer ``write`` (None: no recording; the topics'
    messages in a sample's order, the command's last) and counted on the bus as published;
    logged by :meth:`flush_log`."""

    def __init__(self, run, topics: list, cmd: str | None, write, heads):
        dev = run.device
        self.n_values, self.n_joints = 3 * len(dev.names) + 3, len(dev.names)
        self.rest_xy, self.measured, self.n_act = dev.rest_xy, dev.measured, dev.n_act
        self.write, (self.strain_head, self.cmd_head) = write, heads
        self.published, self.log = run.bus.published, run.log
        self.names = [run.sim_node.resolve(t) for t in topics]
        self.cmd = run.sim_node.resolve(cmd) if cmd else None
        self.strain = "strain" in topics
        # the bag's part, until the stretch ends
        self.stamps: list = []              # each sample's stamp [ns] (its log time)
        self.values, self.readings = array("d"), array("d")
        self.strains, self.commands = array("d"), array("d")
        self.answered: list = []            # the samples a command answered (index)
        # the log's part, up to LOG_STRETCH samples: stamps, the controlled axis in point_c
        # and point_c_measured, the commands' stamps and values
        self.log_stamps: list = []
        self.true, self.read = array("d"), array("d")
        self.cmd_stamps: list = []
        self.cmd_values = array("d")
        self.recorded = 0                   # samples recorded through here so far

    def sample(self, stamp: int, values, d: float, strain, true: float, read: float,
               stretch: bool) -> None:
        """A sample: its stamp [ns] and the controlled axis (from rest) in point_c and
        point_c_measured for the run's log (logged first if the log's part is full), and,
        of a ``stretch``, its values (sample_map's order) and the sensors' readings for
        the bag."""
        log_stamps = self.log_stamps
        if len(log_stamps) >= LOG_STRETCH:
            self.flush_log()
            log_stamps = self.log_stamps
        log_stamps.append(stamp)
        self.true.append(true)
        self.read.append(read)
        if stretch:
            self.stamps.append(stamp)
            self.values.extend(values)
            self.readings.append(d)
            if strain is not None:
                self.strains.extend(strain)

    def command(self, stamp: int, values, stretch: bool, finite: bool) -> None:
        """The command answering the newest sample: for the run's log when ``finite`` (the
        message path's collector logs no other), and for the bag in a ``stretch``."""
        if finite:
            self.cmd_stamps.append(stamp)
            self.cmd_values.extend(values)
        if stretch:
            self.answered.append(len(self.stamps) - 1)
            self.commands.extend(values)

    def __len__(self) -> int:
        return len(self.stamps)

    # -- the bag ------------------------------------------------------------------------
    def flush(self) -> None:
        """Record the stretch's samples (and their commands), in order, and count their
        messages; the bag's part empties."""
        n = len(self.stamps)
        if not n:
            return
        answered = self.answered
        try:
            if self.write is not None:
                self.record(self.stamps, answered, self.values, self.readings, self.strains,
                            self.commands)
        finally:
            self.recorded += n
            self._count(n, len(answered))
            self.stamps, self.answered = [], []
            for buf in (self.values, self.readings, self.strains, self.commands):
                del buf[:]

    def record(self, stamps: list, answered: list, values, readings, strains,
               commands) -> None:
        """Write a stretch: each sample's stamp [ns], the samples a command answered, and
        the samples' values, readings, strains and commands (flat float arrays, in turn)
        on the bag's block writer (the run's second process hands this call over:
        flexgripper.standalone_offload)."""
        stamps = np.array(stamps, dtype=np.int64)
        n = stamps.size
        rows = self._rows(stamps, values, readings, strains, commands)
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

    def _count(self, n: int, answered: int) -> None:
        published = self.published
        for t in self.names:
            published[t] = published.get(t, 0) + n
        if answered:
            published[self.cmd] = published.get(self.cmd, 0) + answered

    def _rows(self, stamps, values, readings, strains, commands) -> list:
        """The stretch's rows, per topic: joint_states, point_c, point_c_measured (strain)
        (and the commands), each filled column by column."""
        n, nj = stamps.size, self.n_joints
        sec, nanosec = np.divmod(stamps, 1_000_000_000)
        v = np.frombuffer(values, dtype=np.float64).reshape(n, self.n_values)
        js = np.empty((n, 2 + 3 * nj))
        js[:, 0], js[:, 1], js[:, 2:] = sec, nanosec, v[:, :3 * nj]
        x0, y0 = self.rest_xy
        pc = np.zeros((n, 9))                       # sec, nanosec, x, y, z, qx, qy, qz, qw
        pc[:, :2] = js[:, :2]
        pc[:, 2], pc[:, 3] = x0 + v[:, 3 * nj], y0 + v[:, 3 * nj + 1]
        pc[:, 7], pc[:, 8] = _half_angle(v[:, 3 * nj + 2])
        rows = [js, pc, self._measured_pose(js[:, :2], readings)]
        if self.strain:
            rows.append(_headed(self.strain_head, np.frombuffer(strains, np.float64)
                                .reshape(n, -1)))
        if self.cmd is not None:
            rows.append(_headed(self.cmd_head, np.frombuffer(commands, np.float64)
                                .reshape(-1, self.n_act)))
        return rows

    def _measured_pose(self, head, readings) -> np.ndarray:
        """point_c_measured's rows (Measurements.pose of each reading) after ``head``."""
        d = np.frombuffer(readings, dtype=np.float64)
        x0, y0 = self.rest_xy
        axis = self.measured.axis
        pm = np.zeros((d.size, 9))
        pm[:, :2] = head
        pm[:, 2] = x0 + d if axis == 0 else x0
        pm[:, 3] = y0 + d if axis == 1 else y0
        if axis == 2:
            pm[:, 7], pm[:, 8] = _half_angle(d)
        else:                                       # (math's sin and cos of 0.0)
            pm[:, 7], pm[:, 8] = math.sin(0.0), math.cos(0.0)
        return pm

    # -- the run's log ------------------------------------------------------------------
    def flush_log(self) -> None:
        """Log the samples (and commands) kept since the last time: what the run's log's
        sample, measured and command keep of each in turn (a command that is not finite is
        not logged, as the message path's collector ignores it); the log's part empties."""
        if not self.log_stamps:
            return
        t = np.array(self.log_stamps, dtype=np.int64) * 1e-9
        true, read = (np.frombuffer(b, dtype=np.float64).copy() for b in (self.true,
                                                                          self.read))
        ct = np.array(self.cmd_stamps, dtype=np.int64) * 1e-9
        c = np.frombuffer(self.cmd_values, dtype=np.float64).reshape(-1, self.n_act).copy()
        self.log_stamps, self.cmd_stamps = [], []
        for buf in (self.true, self.read, self.cmd_values):
            del buf[:]
        log = self.log
        log.samples(t, true)
        log.measured_many(t, read)
        ok = np.isfinite(c).all(axis=1)
        log.commands(ct[ok], c[ok])


def _headed(head, values) -> np.ndarray:
    """Rows of the constant ``head`` followed by each row of ``values``."""
    out = np.empty((values.shape[0], len(head) + values.shape[1]))
    out[:, :len(head)] = head
    out[:, len(head):] = values
    return out


def _half_angle(theta) -> tuple:
    """(sin, cos) of theta / 2 per element, by math's functions (numpy's may differ in the
    last bit)."""
    half = (0.5 * np.asarray(theta, dtype=np.float64)).tolist()
    n = len(half)
    return (np.fromiter(map(math.sin, half), np.float64, n),
            np.fromiter(map(math.cos, half), np.float64, n))
