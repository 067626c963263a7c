"""The in-process run's recording and re-simulation handed to a second process
(flexgripper.offload), and what the run keeps in their place.

- The bag: the child holds the recorder's bag and the numeric tick's writers; the run hands
  it their calls (:class:`RemoteBag`; a stretch of samples as the numbers it is made of:
  its rows are made there, flexgripper.standalone_ledger).
- The re-simulation between the samples (:meth:`Standalone.resimulate`): the commands go a
  thousand at a time as two float arrays (:class:`RemoteBetween`), and the fine samples
  come back through shared memory (a 10 s window of them is 16 MB, tens of milliseconds
  through a pipe).

The run's own state -- its log, the nodes, the bus's counts -- stays in the run, and the
files are what one process writes of the same messages, to the byte
(test_standalone_offload).
"""

from __future__ import annotations

import contextlib
import mmap
import os
import tempfile
import time
from array import array

import numpy as np

from .analysis.resim import Between, blas_on_one_thread, floats
from .offload import Offload

__all__ = ["hand_off", "RemoteBag", "RemoteBetween"]

_COMMANDS = 1024            # commands held before they go to the re-simulation
_RESERVE = 64 << 20         # bytes of fine samples the child takes ahead, at most


def hand_off(run) -> Offload | None:
    """Fork the second process for ``run`` (a Standalone) and hand it the recording (its
    bag and the numeric tick's writers) and ``run.between``; the run's references to them
    become the remote ones. None, and nothing changed, if the system refuses a process."""
    targets, rec, between = {}, run.recorder, run.between
    if rec is not None:
        bag = rec.writer
        targets.update({"bag.write": bag.write, "bag.write_cdr": bag.write_cdr,
                        "bag.update_run_metadata": bag.update_run_metadata,
                        "bag.flush": bag.flush, "bag.close": bag.close,
                        "bag.counts": lambda: (bag.message_count,
                                               bag.committed_message_count)})
        targets.update(run.sampler.targets())
        bag._file.flush()                   # (the child writes on from here)
    shared = None
    if between is not None:
        shared = _shared_file()
        targets.update(_between_targets(between, shared))
    # the child's BLAS on one thread from its start (the same bits as one process, no
    # thread spinning on the run's core), the run's too while the child lives (its
    # products are small)
    blas = blas_on_one_thread()
    try:
        offload = Offload(targets, at_eof="bag.close" if rec is not None else None)
    except OSError:                         # (a limit on processes, or on memory)
        if shared is not None:
            os.close(shared)
        if blas is not None:
            blas.restore_original_limits()
        return None
    if blas is not None:
        offload.closing.append(blas.restore_original_limits)
    parts = [rec is not None, between is not None]
    if rec is not None:
        _disown(rec.writer)
        rec.writer = RemoteBag(offload, rec.writer.path, parts)
        run.sampler.hand_off(offload)
    if between is not None:
        offload.call("between.reserve")
        remote = RemoteBetween(offload, shared, parts, between.engine.modal_input.shape[1])
        run.command_listeners[:] = [remote.add if f == between.add else f
                                    for f in run.command_listeners]
        run.between = remote
    return offload


def _disown(bag) -> None:
    """The parent's copy of a bag the child now writes: its file and lock let go, never
    written again (closed by the child)."""
    bag._file.close()                       # (its buffer is empty: nothing is written)
    if bag._lock is not None:
        os.close(bag._lock[0])              # (the child's descriptor holds the lock)
    bag._lock, bag._closed = None, True


def _release(offload: Offload, parts: list, mine: int) -> None:
    """A remote part is done; the child ends with the last."""
    parts[mine] = False
    if not any(parts):
        offload.close()


class RemoteBag:
    """The recorder's bag once the second process holds it: the writes the recorder makes
    are handed over (in order, with the arguments as they are at the call), ``close``
    waits for the bag's close there."""

    def __init__(self, offload: Offload, path, parts: list):
        self._offload, self.path, self._parts = offload, path, parts

    def write(self, topic: str, msg, log_time_ns: int, publish_time_ns: int | None = None):
        self._offload.call("bag.write", topic, msg, log_time_ns, publish_time_ns)

    def write_cdr(self, topic: str, data: bytes, log_time_ns: int,
                  publish_time_ns: int | None = None):
        self._offload.call("bag.write_cdr", topic, data, log_time_ns, publish_time_ns)

    def update_run_metadata(self, values) -> None:
        self._offload.call("bag.update_run_metadata", dict(values))

    def flush(self) -> None:
        self._offload.call("bag.flush")

    @property
    def message_count(self) -> int:
        return self._offload.ask("bag.counts")[0]

    @property
    def committed_message_count(self) -> int:
        return self._offload.ask("bag.counts")[1]

    def close(self) -> None:
        if self._parts[0]:
            try:
                self._offload.ask("bag.close")
            finally:
                _release(self._offload, self._parts, 0)


def _shared_file() -> int:
    """A file in memory, open in both processes, for the fine samples."""
    if hasattr(os, "memfd_create"):
        return os.memfd_create("flexgripper-between")
    with tempfile.TemporaryFile() as f:
        return os.dup(f.fileno())


def _between_targets(between, fd: int) -> dict:
    """The re-simulation's calls in the child: commands in batches, done, and finish,
    whose fine samples are joined into the shared file ``fd`` (their sizes and the rest of
    the result go by the pipe); ``reserve`` takes the file's pages while the child waits
    for work, so that the finish does not."""
    def add_many(t, forces):
        between.add_many(np.frombuffer(t), np.frombuffer(forces).reshape(len(t), -1))

    def reserve():
        allocate = getattr(os, "posix_fallocate", None)
        if allocate is not None:
            with contextlib.suppress(OSError):  # (a speed-up only)
                allocate(fd, 0, min(16 * between.fine_samples(), _RESERVE))

    def finish(end=None, progress=None):
        maps = []

        def into(sizes):
            total = 8 * sum(sizes)
            os.ftruncate(fd, total)
            if not total:
                return [np.empty(0) for _ in sizes]
            maps.append(mmap.mmap(fd, total))
            return _views(maps[0], sizes)
        out = between.finish(end=end, progress=progress, into=into)
        result = [a.size for pair in out.windows for a in pair], out.peak_stress_ratio, \
            out.picture, between.done
        del out, into                           # (no view left when the map closes)
        for m in maps:
            m.close()
        return result

    return {"between.add_many": add_many, "between.finish": finish,
            "between.reserve": reserve, "between.done": lambda: between.done}


def _views(buffer, sizes: list) -> list:
    """Float arrays of ``sizes`` one after another in ``buffer``."""
    out, at = [], 0
    for n in sizes:
        out.append(np.frombuffer(buffer, dtype=np.float64, count=n, offset=at) if n else
                   np.empty(0))
        at += 8 * n
    return out


class RemoteBetween:
    """:class:`~flexgripper.analysis.resim.BetweenSamples` once the second process holds
    it: ``add`` keeps each command's time and values (of ``actuators`` numbers: others are
    ignored here, as there) and hands them over a thousand at a time, to its ``add_many``;
    ``finish`` the result, ``done`` the time re-simulated there. ``wall_time`` is the time
    the run spent handing commands over (the re-simulation's own is the other process's)."""

    def __init__(self, offload: Offload, fd: int, parts: list, actuators: int):
        self._offload, self._fd, self._parts = offload, fd, parts
        self._na = actuators
        self._t, self._f = array("d"), array("d")
        self.wall_time = 0.0
        self._finished = None               # (done, the result) once finished

    def add(self, t: float, force) -> None:
        if type(force) is not list:
            force = floats(force)
        if force is None or len(force) != self._na:
            return
        try:
            self._f.fromlist(force)         # (all of them or, on an error, none)
        except TypeError:                   # (numbers as strings, say: as add takes them)
            force = floats(force)
            if force is None:
                return
            self._f.fromlist(force)
        self._t.append(t)
        if len(self._t) >= _COMMANDS:
            self._hand()

    def _hand(self) -> None:
        if self._t:
            t0 = time.perf_counter()
            self._offload.call("between.add_many", self._t, self._f)
            self._t, self._f = array("d"), array("d")
            self.wall_time += time.perf_counter() - t0

    @property
    def done(self) -> float:
        if self._finished is not None:
            return self._finished[0]
        self._hand()
        return self._offload.ask("between.done")

    def finish(self, end: float | None = None, progress=None) -> Between:
        """The result (the second process ends once the bag is closed too); asked again,
        the same result."""
        if self._finished is not None:
            return self._finished[1]
        self._hand()
        try:
            sizes, peak, picture, done = self._offload.ask("between.finish", end,
                                                           progress=progress)
            arrays = self._read(sizes)
        finally:
            os.close(self._fd)
            _release(self._offload, self._parts, 1)
        self._finished = done, Between(list(zip(arrays[0::2], arrays[1::2])), peak, picture)
        return self._finished[1]

    def _read(self, sizes: list) -> list:
        """The fine samples' arrays from the shared file, mapped (copied on write)."""
        total = 8 * sum(sizes)
        if not total:
            return [np.empty(0) for _ in sizes]
        return _views(mmap.mmap(self._fd, total, access=mmap.ACCESS_COPY), sizes)
