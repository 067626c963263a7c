"""Lockstep: which command answers which sample, and when the device may step.

The device publishes sample k stamped t_k and advances to t_k+1 only when it holds the
command that answers sample k (SPEC section 4, ``step_mode: lockstep``):

- a stamped command (``joint_command``) whose ``header.stamp`` equals t_k, or
- any unstamped command (``force_command``) that arrives after sample k was published.

A stamped command for an earlier sample is *stale*: its force is applied (the newest
command holds, as a driver holds it) but it answers nothing. One stamped ahead of t_k is
refused by the device. When ``timeout`` wall seconds pass without an answer, the device
steps with the held command and the sample counts as *late* -- except before the first
command ever arrived (nobody is commanding yet: an idle device just keeps time).

Transport-free: the device node asks :meth:`Gate.due` after each command and on a wall
timer; the in-process bus, whose delivery is instantaneous, asks at each period instead.
"""

from __future__ import annotations

from enum import Enum

__all__ = ["Gate", "Offer"]


class Offer(Enum):
    ANSWER = "answer"        # answers the pending sample
    EXTRA = "extra"          # a further command for a sample already answered
    STALE = "stale"          # stamped with an earlier sample
    AHEAD = "ahead"          # stamped after the newest sample: refused


class Gate:
    """The lockstep bookkeeping of one device (times in ns, wall clock in s)."""

    def __init__(self, timeout_s: float):
        self.timeout = float(timeout_s)
        self.reset()

    def reset(self) -> None:
        self.stamp_ns: int | None = None     # t_k of the newest published sample
        self.published_wall = 0.0
        self.answered = False
        self.started = False                 # a command has arrived since the reset
        self.late = 0
        self.stale = 0

    def published(self, stamp_ns: int, wall_s: float) -> None:
        self.stamp_ns, self.published_wall, self.answered = stamp_ns, wall_s, False

    def offer(self, stamp_ns: int | None = None) -> Offer:
        """A command arrives (``stamp_ns`` for a stamped one): what it answers."""
        self.started = True
        if stamp_ns is not None and self.stamp_ns is not None:
            if stamp_ns > self.stamp_ns:
                return Offer.AHEAD
            if stamp_ns < self.stamp_ns:
                self.stale += 1
                return Offer.STALE
        if self.stamp_ns is None or self.answered:
            return Offer.EXTRA
        self.answered = True
        return Offer.ANSWER

    def deadline(self) -> bool:
        """The next period has come (the bus's deadline): True if the sample went
        unanswered and counts as late."""
        if self.answered or not self.started or self.stamp_ns is None:
            return False
        self.late += 1
        return True

    def due(self, wall_s: float) -> bool | None:
        """None: keep waiting; False: step, answered; True: step, the sample was late."""
        if self.stamp_ns is None or self.answered:
            return False
        if wall_s - self.published_wall < self.timeout:
            return None
        if self.started:
            self.late += 1
            return True
        return False
