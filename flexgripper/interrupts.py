"""Ctrl-C and SIGTERM as KeyboardInterrupt, raised only where it is safe.

The command line turns both signals into KeyboardInterrupt so that a command finishes its
files and reports what it did instead of dying mid-write. Inside :func:`deferred` (a run
that is writing a bag) the signal only marks a request, and :func:`check` raises it at the
next safe point (between two stretches of simulated time), never inside a write.
"""

from __future__ import annotations

import contextlib
import signal
import threading

__all__ = ["as_interrupts", "deferred", "check"]

_state = {"deferred": 0, "pending": False}


def _handler(signum, frame):
    if _state["deferred"]:
        _state["pending"] = True
    else:
        raise KeyboardInterrupt


@contextlib.contextmanager
def as_interrupts():
    """SIGINT and SIGTERM raise KeyboardInterrupt (deferred where :func:`deferred` asks)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, _handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _state["pending"] = False


@contextlib.contextmanager
def deferred():
    """Hold a signal until the next :func:`check`."""
    _state["deferred"] += 1
    try:
        yield
    finally:
        _state["deferred"] -= 1


def check() -> None:
    """Raise KeyboardInterrupt if a signal came since the last check."""
    if _state["pending"]:
        _state["pending"] = False
        raise KeyboardInterrupt
