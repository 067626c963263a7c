"""An in-process message bus in simulated time: ROS 2's topics, timers and services
without ROS, deterministic and as fast as the nodes can go.

Semantics (all in simulated time, nanoseconds):

- a timer fires at start, start + period, ...; timers due at the same instant fire in the
  order they were created;
- ``publish`` delivers to every subscriber of the topic at the current instant, after the
  callback that published returns, in the order of publication (no re-entrancy, no loss:
  the bus stands for a reliable, zero-latency transport);
- a service call runs the server's callback at once and returns its answer;
- a timer with a ``batch`` callback is given its firings before the next other timer's
  (at its instant too, if it was made first) in one call, ``batch(first_ns, period_ns,
  count)``: it fires them in order, setting ``now_ns`` to each, with nothing else due in
  between (the in-process run's samples: what each would do, without a heap operation and
  a callback per sample).

Topic names are fully qualified (``/gripper/force_command``); :meth:`Bus.node` gives a view
that resolves relative names in a namespace, as rclpy does.
"""

from __future__ import annotations

import heapq
import itertools
from collections import deque

from ..errors import InputError

__all__ = ["Bus", "BusNode"]


def resolve(namespace: str, node_name: str, name: str) -> str:
    """ROS 2 name resolution: absolute, ``~/private`` or relative to the namespace."""
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    if name.startswith("/"):
        return name
    if name.startswith("~"):
        return f"{ns}/{node_name}{name[1:]}"
    return f"{ns}/{name}"


class Bus:
    def __init__(self):
        self.now_ns = 0
        self._timers = []                  # heap of (due, seq, period, callback)
        self._seq = itertools.count()
        self._subs: dict[str, list] = {}
        self._services: dict[str, object] = {}
        self._pending = deque()
        self._delivering = False
        self.published: dict[str, int] = {}
        self._listeners = []               # (callback, the topics it wants or None: all)
        self._routes: dict[str, tuple] = {}   # topic -> (listeners, subscribers), cached
        self.wiring = 0                    # subscriptions and listeners added so far
        self._batches: dict[int, object] = {}  # a timer's seq -> its batch callback

    # -- wiring ---------------------------------------------------------------------
    def subscribe(self, topic: str, callback) -> None:
        self._subs.setdefault(topic, []).append(callback)
        self._routes.clear()
        self.wiring += 1

    def listen(self, callback, topics=None) -> None:
        """``callback(topic, msg, now_ns)`` for every message on every topic (a recorder),
        or on ``topics`` only; listeners are called in the order they were added."""
        self._listeners.append((callback, None if topics is None else frozenset(topics)))
        self._routes.clear()
        self.wiring += 1

    def unlisten(self, callback) -> None:
        """The listener ``callback`` hears nothing more (a recorder whose bag is closed)."""
        self._listeners = [(cb, want) for cb, want in self._listeners if cb != callback]
        self._routes.clear()
        self.wiring += 1

    def _route(self, topic: str) -> tuple:
        """The listeners and subscribers of ``topic``, found once until the wiring changes."""
        route = self._routes[topic] = (
            tuple(cb for cb, want in self._listeners if want is None or topic in want),
            tuple(self._subs.get(topic, ())))
        return route

    def timer(self, period_ns: int, callback, start_ns: int | None = None,
              batch=None) -> None:
        """``callback(now_ns)`` every ``period_ns`` from ``start_ns`` (default now);
        ``batch(first_ns, period_ns, count)``: its firings before any other timer's, in one
        call (see the module)."""
        if period_ns <= 0:
            raise InputError([f"timer period: must be > 0 ns, got {period_ns}"])
        due = self.now_ns if start_ns is None else start_ns
        seq = next(self._seq)
        if batch is not None:
            self._batches[seq] = batch
        heapq.heappush(self._timers, (due, seq, period_ns, callback))

    def at(self, time_ns: int, callback) -> None:
        """Run ``callback(now_ns)`` once at ``time_ns``."""
        heapq.heappush(self._timers, (time_ns, next(self._seq), 0, callback))

    def service(self, name: str, callback) -> None:
        if name in self._services:
            raise InputError([f"service {name}: already served"])
        self._services[name] = callback

    def call(self, name: str, *args):
        if name not in self._services:
            raise InputError([f"service {name}: nobody serves it (services: "
                              f"{', '.join(self._services) or 'none'})"])
        return self._services[name](*args)

    # -- traffic --------------------------------------------------------------------
    def publish(self, topic: str, msg) -> None:
        self._pending.append((topic, msg))
        self.published[topic] = self.published.get(topic, 0) + 1
        if not self._delivering:
            self._deliver()

    def _deliver(self) -> None:
        self._delivering = True
        pending, routes = self._pending, self._routes
        try:
            while pending:
                topic, msg = pending.popleft()
                listeners, subscribers = routes.get(topic) or self._route(topic)
                now = self.now_ns
                for listener in listeners:
                    listener(topic, msg, now)
                for cb in subscribers:
                    cb(msg)
        finally:
            self._delivering = False

    def run_until(self, end_ns: int) -> None:
        """Fire every timer due up to and including ``end_ns``."""
        timers, batches = self._timers, self._batches
        while timers and timers[0][0] <= end_ns:
            due, seq, period, cb = timers[0]
            if seq in batches and self._batch(batches[seq], end_ns):
                continue
            self.now_ns = due
            if period:                     # the next firing replaces this one: one heap pass
                heapq.heapreplace(self._timers, (due + period, seq, period, cb))
            else:
                heapq.heappop(self._timers)
            self._delivering = True
            try:
                cb(due)
            finally:
                self._delivering = False
            self._deliver()
        self.now_ns = max(self.now_ns, end_ns)

    def _batch(self, batch, end_ns: int) -> bool:
        """The firings of the timer on top before any other timer's and up to ``end_ns``,
        by its batch callback; False when there are fewer than two."""
        timers = self._timers
        due, seq, period, cb = timers[0]
        last = end_ns
        if len(timers) > 1:                # the next other: its instant is this timer's
            nxt_due, nxt_seq = min(timers[1:3])[:2]     # too if this one was made first
            last = min(last, nxt_due if seq < nxt_seq else nxt_due - 1)
        count = (last - due) // period + 1
        if count < 2:
            return False
        self.now_ns = due
        try:
            batch(due, period, count)
        finally:                           # the next firing: after the last that fired
            heapq.heapreplace(timers, (self.now_ns + period, seq, period, cb))
        return True

    def node(self, name: str, namespace: str = "gripper") -> "BusNode":
        return BusNode(self, name, namespace)


class BusNode:
    """A node's view of the bus: names resolved in its namespace."""

    def __init__(self, bus: Bus, name: str, namespace: str):
        self.bus, self.name, self.namespace = bus, name, namespace
        self._resolved: dict[str, str] = {}

    def resolve(self, name: str) -> str:
        full = self._resolved.get(name)
        if full is None:
            full = self._resolved[name] = resolve(self.namespace, self.name, name)
        return full

    def publish(self, topic: str, msg) -> None:
        self.bus.publish(self.resolve(topic), msg)

    def subscribe(self, topic: str, callback) -> None:
        self.bus.subscribe(self.resolve(topic), callback)

    def timer(self, rate_hz: float, callback) -> None:
        self.bus.timer(int(round(1e9 / rate_hz)), callback)

    def service(self, name: str, callback) -> None:
        self.bus.service(self.resolve(name), callback)

    def publish_all(self, items) -> None:
        bus, resolved = self.bus, self._resolved
        if not bus._delivering:            # each delivered before the next is published
            for topic, msg in items:
                bus.publish(resolved.get(topic) or self.resolve(topic), msg)
            return
        pending, published = bus._pending, bus.published    # inside a callback: queued
        for topic, msg in items:
            full = resolved.get(topic) or self.resolve(topic)
            pending.append((full, msg))
            published[full] = published.get(full, 0) + 1
