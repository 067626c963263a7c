"""A second process that makes the calls a run hands it, in order, beside the run.

Why: the in-process run is one Python thread, and on a machine of two cores or more the
work that the run does not depend on -- the bag's encoding, the re-simulation between the
samples -- can go on beside it. A forked child holds a copy of every object as it was at
the fork; the parent hands it calls of those objects by name (``targets``), in batches
through a pipe, and the child makes them in the order they were handed, so that what it
writes is what the parent would have written, to the byte. multiprocessing's pools do not
fit: they send the function with each call and start children that do not hold the
parent's objects; here the objects stay where they are and only the arguments travel.

Errors: a call that fails there is raised here at the next call handed over (and at every
one after: the calls after it are not made, as they would not have been in one process);
a call that waits for its result (:meth:`Offload.ask`) raises its own error. The child
ignores Ctrl-C and SIGTERM (the parent finishes it), and when the parent is gone without a
word it makes the ``at_eof`` target's call (closing the bag: what was recorded is kept).
"""

from __future__ import annotations

import contextlib
import gc
import os
import pickle
import select
import signal
import socket
import sys
import warnings
from multiprocessing.connection import Connection

__all__ = ["Offload", "OffloadError", "available"]

# calls are held until they are this many, or this many bytes (a send costs tens of
# microseconds; a stretch of samples is some tens of kB and goes at once)
_BATCH, _BATCH_BYTES = 64, 1 << 16
_PROTOCOL = pickle.HIGHEST_PROTOCOL
_ROOM = 4 << 20             # bytes the pipe holds each way (the system may give less)


class OffloadError(RuntimeError):
    """The second process ended, or sent what cannot be read back."""


def available() -> bool:
    """Whether a run can hand work to a second process: fork exists and this process may
    use two CPUs or more."""
    if not hasattr(os, "fork"):
        return False
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else range(
        os.cpu_count() or 1)
    return len(cpus) >= 2


class Offload:
    """The forked child and the parent's end of the pipe: :meth:`call` hands a call over,
    :meth:`ask` waits for one's result, :meth:`close` ends the child.

    ``targets``: name -> callable, the same in both processes (made before the fork: the
    child holds their copies); ``at_eof``: the name of the one to call in the child when
    the parent goes without closing."""

    def __init__(self, targets: dict, at_eof: str | None = None):
        """Fork the child now (an OSError if the system refuses, nothing changed)."""
        sys.stdout.flush()
        sys.stderr.flush()
        here, there = _pipe()
        # no full collection while the child lives: it would touch every old object's page,
        # each then copied for this process (the 20 s run: 0.48 s with collections, 0.39 s
        # frozen); unfrozen when the child ends, with whatever was frozen before (the
        # collector cannot tell them apart; 3.12 starts with a few hundred)
        gc.freeze()
        stops = {signal.SIGINT, signal.SIGTERM}
        held = signal.pthread_sigmask(signal.SIG_BLOCK, stops)   # (none lands in between)
        try:
            with warnings.catch_warnings():     # (3.12 warns of a fork beside threads:
                warnings.simplefilter("ignore", DeprecationWarning)   # BLAS's, idle)
                pid = os.fork()
        except OSError:                     # (too many processes, no memory: as before)
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
            gc.unfreeze()
            here.close()
            there.close()
            raise
        if pid == 0:                        # the child: serve, and never return
            code = 1
            try:
                here.close()
                for stop in stops:
                    signal.signal(stop, signal.SIG_IGN)
                signal.pthread_sigmask(signal.SIG_SETMASK, held)
                _serve(there, targets, at_eof)
                code = 0
            finally:
                os._exit(code)
        signal.pthread_sigmask(signal.SIG_SETMASK, held)   # (one that came: the parent's)
        there.close()
        self.pid, self._conn = pid, here
        self._waiting = select.poll()       # (the child's word waiting on the pipe)
        self._waiting.register(here.fileno(), select.POLLIN)
        self._calls: list = []              # pickled, not yet sent (_held bytes)
        self._held = 0
        self.error: BaseException | None = None     # a call's there, raised at every call
        self.closing: list = []             # f(): called here once the child has ended

    def call(self, name: str, *args) -> None:
        """``targets[name](*args)`` in the child, after every call handed over before, with
        the arguments as they are now (pickled at once: a message the caller fills again
        goes as it was)."""
        data = pickle.dumps((name, args, False), protocol=_PROTOCOL)
        self._calls.append(data)
        self._held += len(data)
        if self._held >= _BATCH_BYTES or len(self._calls) >= _BATCH:
            self.send()

    def send(self) -> None:
        """Hand the calls held over now; an error of one before is raised."""
        self._take_errors()
        if self.error is not None:
            raise self.error
        self._send()

    def ask(self, name: str, *args, progress=None):
        """``targets[name](*args)`` in the child after every call before, and its result
        (its error raised here). ``progress``: given to the call as ``progress=``, and
        called here with what the child's call passes it. Made even after an error of a
        call before (a close must be)."""
        self._calls.append(pickle.dumps((name, args, True if progress is None else
                                         "progress"), protocol=_PROTOCOL))
        self._take_errors()
        self._send()
        while True:
            kind, value = self._recv()
            if kind == "progress":
                progress(*value)
            elif kind == "error":
                self.error = self.error or value
            elif kind == "raise":
                raise value
            else:
                return value

    def close(self) -> None:
        """End the child (after the calls handed over) and wait for it."""
        if self.pid is None:
            return
        try:
            self._calls.append(pickle.dumps((None, (), False)))
            self._send()
        except OffloadError:
            pass                            # (gone already: nothing more to say to it)
        finally:
            self._conn.close()
            os.waitpid(self.pid, 0)
            self.pid = None
            gc.unfreeze()
            for f in self.closing:
                f()

    # -- the pipe ---------------------------------------------------------------------
    def _send(self) -> None:
        if not self._calls:
            return
        data = pickle.dumps(self._calls, protocol=_PROTOCOL)
        self._calls, self._held = [], 0
        try:
            self._conn.send_bytes(data)
        except OSError as exc:
            raise OffloadError(f"the run's second process (pid {self.pid}) ended: {exc}") \
                from None

    def _recv(self):
        try:
            return self._conn.recv()
        except (EOFError, OSError) as exc:
            raise OffloadError(f"the run's second process (pid {self.pid}) ended without "
                               f"an answer ({exc or 'end of pipe'})") from None

    def _take_errors(self) -> None:
        while self.error is None and self._waiting.poll(0):   # (Connection.poll builds a
            kind, value = self._recv()                        # selector each time: 5 us)
            if kind == "error":
                self.error = value


def _pipe() -> tuple:
    """Two connected ends, with room for a few megabytes each way (as much as the system
    lets a process ask for): the parent goes on while the child is busy with a long call,
    where the default 200 kB would hold it back a few milliseconds later."""
    ends = socket.socketpair()
    for end in ends:
        for option in (socket.SO_SNDBUF, socket.SO_RCVBUF):
            with contextlib.suppress(OSError):
                end.setsockopt(socket.SOL_SOCKET, option, _ROOM)
    return tuple(Connection(end.detach()) for end in ends)


def _serve(conn, targets: dict, at_eof: str | None) -> None:
    """The child's loop: batches of pickled (name, args, reply) made in turn until a name
    None; after a call that failed, only those that reply are made."""
    failed = False
    while True:
        try:
            calls = pickle.loads(conn.recv_bytes())
        except EOFError:                    # the parent is gone: keep what was recorded
            if at_eof is not None:
                with contextlib.suppress(BaseException):
                    targets[at_eof]()
            return
        for call in calls:
            name, args, reply = pickle.loads(call)
            if name is None:
                return
            if failed and not reply:
                continue
            kwargs = {"progress": lambda *a: conn.send(("progress", a))} \
                if reply == "progress" else {}
            try:
                result = targets[name](*args, **kwargs)
            except BaseException as exc:    # (all of them: the parent raises it)
                failed = failed or not reply
                conn.send(("raise" if reply else "error", _sendable(exc)))
                continue
            if reply:
                conn.send(("ok", result))


def _sendable(exc: BaseException) -> BaseException:
    """``exc`` if it survives a pickle round trip, else an OffloadError that says it."""
    try:
        pickle.loads(pickle.dumps(exc))
        return exc
    except Exception:
        return OffloadError(f"in the run's second process: {type(exc).__name__}: {exc}")
