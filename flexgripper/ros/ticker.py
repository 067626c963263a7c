"""A periodic callback on its own thread, on an absolute schedule (the sim node's tick).

Why not an rclpy timer: each wake of rclpy's executor costs about half a millisecond of
Python with a node's timers, subscriptions and parameter services (measured on Jazzy: a
1 kHz timer alone kept the sim node at 65 % of a core), so at 1 kHz the ticks queue
behind each other and behind every other callback. This thread sleeps to the next
deadline (t0 + k period, so lateness does not accumulate) and publishes directly -- rclpy
publishers may be used from any thread -- while the executor keeps the subscriptions,
services and low-rate timers. Callbacks that touch the same state share ``lock``.
"""

from __future__ import annotations

import ctypes
import os
import sys
import threading
import time

__all__ = ["Ticker"]

_PR_SET_TIMERSLACK = 29


def _tight_sleeps() -> None:
    """Ask Linux for 1 us timer slack on this thread (default 50 us), best effort."""
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_TIMERSLACK, 1000, 0, 0, 0)
        except (OSError, AttributeError):
            pass


class Ticker:
    def __init__(self, period_s: float, callback, lock: threading.Lock, name="tick",
                 priority: int = 0, log=None):
        """``priority`` 1..99: run the thread SCHED_FIFO at that priority (Linux; needs
        root, CAP_SYS_NICE or an rtprio limit; refused with a log line otherwise)."""
        self.period = float(period_s)
        self.priority = int(priority)
        self.log = log or (lambda level, text: None)
        self.callback = callback
        self.lock = lock
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> "Ticker":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=1.0)

    def _run(self) -> None:
        _tight_sleeps()
        if self.priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.priority))
            except (OSError, AttributeError) as exc:
                self.log("warn", f"realtime_priority: {self.priority} refused by the system "
                                 f"({exc}); the tick runs with normal scheduling")
        period, clock = self.period, time.monotonic
        deadline = clock()
        while not self._stop.is_set():
            with self.lock:
                self.callback()
            deadline += period
            now = clock()
            if now - deadline > period:        # far behind (a stall): start afresh
                deadline = now
            elif deadline > now:
                time.sleep(deadline - now)
