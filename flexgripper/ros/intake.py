"""A node's high-rate subscriptions served by a thread of their own, not by the executor.

Why: each wake of rclpy's executor is a fair amount of Python: it rebuilds its wait set
from every timer, service and subscription of the node (its parameter and type-description
services alone are seven) and runs the callback as a task. A 1 kHz PoseStamped
subscription so served costs 153 us of CPU a message; on a wait set of its own, 47 us
(``benchmarks/ros_intake.py``, Jazzy, Cyclone DDS; 466 us against 87 us timed by hand
on a busier day).
At 1 kHz that was most of a core over three nodes. rclpy's ``wait_for_message`` waits the
same way; no rclpy executor serves one subscription alone.

The subscriptions are the node's own (the graph, their QoS and ``ros2 topic info`` are as
before): they are created in a callback group the executor never runs (:class:`_Elsewhere`),
so it leaves them out of its wait set, and the thread waits on them, takes every message
that has arrived, and calls their callbacks in arrival order per subscription. Callbacks
that share state with the executor's take the node's lock themselves. A callback that
raises is raised again in the executor (as a task), so it ends the node's spin as it
would have there.

A node on simulated time (``use_sim_time``) keeps its subscriptions on the executor: its
clock follows /clock in the executor's callbacks, and a message taken on another thread
would be timed by a clock that lags it or runs ahead (a recorder's log times off by
milliseconds, a controller's sample ages beyond its loop delay). So does the sim node in
lockstep (``served=False``), the one mode that runs on /clock: the answers pace its loop,
not the cost of a wake.
"""

from __future__ import annotations

import threading
from contextlib import ExitStack

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

__all__ = ["Intake"]

#: [s] how long the thread waits before it looks whether it should stop
POLL = 0.05


class _Elsewhere(CallbackGroup):
    """A callback group whose entities the executor never waits on or runs."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class Intake:
    """``subscribe`` like ``Node.create_subscription``, then ``start``; ``stop`` before the
    node is destroyed (``after`` each batch of messages: a callback, e.g. to wake the
    executor for a task that waits on them)."""

    def __init__(self, node, name: str = "intake", after=None, served: bool = True):
        self.node, self.after = node, after
        #: whether this thread serves the subscriptions (else the executor: on simulated
        #: time, or when the node says so)
        self.served = served and not node.get_parameter("use_sim_time").value
        self.group = _Elsewhere()
        self._subs: list = []             # (subscription, callback, with_info)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def subscribe(self, msg_type, topic: str, callback, qos, raw: bool = False,
                  with_info: bool = False):
        """A subscription whose ``callback(msg)`` (``with_info``: ``callback(msg, info)``,
        info the middleware's dict of timestamps) runs on this thread (or the executor's,
        on simulated time)."""
        if not self.served:
            return self.node.create_subscription(msg_type, topic, callback, qos, raw=raw)
        sub = self.node.create_subscription(msg_type, topic, callback, qos, raw=raw,
                                            callback_group=self.group)
        self._subs.append((sub, callback, with_info))
        return sub

    def start(self) -> "Intake":
        if self._subs:
            self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=2 * POLL + 1.0)

    def _run(self) -> None:
        context = self.node.context
        wait_set = _rclpy.WaitSet(len(self._subs), 0, 0, 0, 0, 0, context.handle)
        timeout = int(POLL * 1e9)
        while not self._stop.is_set() and context.ok():
            try:
                with ExitStack() as handles:
                    wait_set.clear_entities()
                    for sub, _, _ in self._subs:
                        handles.enter_context(sub.handle)
                        wait_set.add_subscription(sub.handle)
                    wait_set.wait(timeout)
                    ready = wait_set.get_ready_entities("subscription")
                    if ready and self._take(ready) and self.after is not None:
                        self.after()
            except Exception as exc:
                if not (self._stop.is_set() or not context.ok()):
                    self._fail(exc)       # (else the context or a handle went down)
                return

    def _fail(self, exc: Exception) -> None:
        """A callback's exception, raised in the executor's spin (as a callback of its
        own would be), or here when the node has no executor."""
        executor = self.node.executor
        if executor is None:
            raise exc

        def fail():
            raise exc
        executor.create_task(fail)

    def _take(self, ready) -> int:
        """Every message that has arrived on the ready subscriptions, to their callbacks;
        how many."""
        n = 0
        for sub, callback, with_info in self._subs:
            if sub.handle.pointer not in ready:
                continue
            while not self._stop.is_set():
                got = sub.handle.take_message(sub.msg_type, sub.raw)
                if got is None:
                    break
                n += 1
                if with_info:
                    callback(*got)
                else:
                    callback(got[0])
        return n
