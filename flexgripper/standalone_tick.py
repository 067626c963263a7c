"""The device's sample on the in-process bus as numbers: one sample's whole traffic
(joint_states, point_c, point_c_measured, strain, and the controller's command in reply)
without a message object.

Why: on the bus a sample's messages exist only to be taken apart again, by the recorder
(into its layout's values), by the run's log and by the controller (one number each). At
1 kHz, building, delivering and taking apart five messages a sample was most of a run's
time. Here the device's, the controller's and the recorder's own logic run in the order the
bus runs them, on the numbers the messages would hold, so the bag, the run's log and every
node's state are the message path's, bit for bit (test_standalone_tick checks both
paths).

It serves only where the bus would do nothing else with those messages: no lockstep, no
object placed between the jaws, a controller that answers each sample on force_command or
voltage_command, and no subscriber or listener but the run's own; anything else takes the
message path. Before the run, the recorder learns each topic's layout from messages the
nodes' own builders make of test numbers, and the rows made here of the same numbers must
be those messages' values.
"""

from __future__ import annotations

import math
from array import array

import numpy as np

from .nodes.pose import reading_axis, sample_axis
from .nodes.samples import probe_sample, sample_rows
from .standalone_ledger import SampleLedger

__all__ = ["SampleTick"]

_COMMANDS = ("force_command", "voltage_command")
_STRETCH = 16          # samples worth a ledger (its flush costs a few tens of microseconds)


class SampleTick:
    """The device's publish timer of a :class:`~flexgripper.standalone.Standalone`:
    ``tick(now_ns)`` publishes one sample, by numbers where it can (see the module), and
    ``batch(first_ns, period_ns, count)`` a stretch of them (the bus's batch of the timer:
    the rows of a long stretch recorded at once, flexgripper.standalone_ledger). Made once
    the run's own wiring is done: whatever is added after is a user's."""

    def __init__(self, run):
        self.run = run
        dev, c = run.device, run.controller
        self.wiring = run.bus.wiring
        self.numeric_ticks = 0
        self.ledger = None
        self._writing = None                  # (topics, writers, heads, command topic)
        self._markers = run.sim_node.resolve("markers")
        self._draw_there = None               # the markers' call in a second process
        eligible = (dev.gate is None and not dev.fixed and dev.clock_mode == "external"
                    and (c is None or (c.params["trigger"] == "point_c"
                                       and c.params["command_topic"] in _COMMANDS
                                       and c.params["feedback"] in ("point_c",
                                                                    "point_c_measured"))))
        self.numbers = self._prepare() if eligible else None

    def numeric(self) -> bool:
        """Whether the next sample can go by numbers."""
        run = self.run
        return self.numbers is not None and run.bus.wiring == self.wiring and \
            (run.device.grip is None or not run.device.sim.placed)

    def tick(self, now_ns: int) -> None:
        if self.numeric():
            self.numeric_ticks += 1
            return self.numbers(now_ns, False)
        self.run.sim_node.publish_all(self.run.device.on_timer(now_ns))

    def markers(self, now: int) -> None:
        """The device's marker timer. By numbers nobody but the run's recorder takes the
        markers (:meth:`numeric`): without a recording they are counted on the bus, not
        drawn; handed to a second process, they are drawn and recorded there, from the
        state (40 bytes where the picture is 32 kB; :meth:`hand_off`); anything else
        publishes them."""
        run = self.run
        bus = run.bus
        if self.numeric() and (run.recorder is None or self._draw_there is not None and
                               not bus._pending):     # (else recorded after those)
            published = bus.published
            published[self._markers] = published.get(self._markers, 0) + 1
            if run.recorder is not None:   # (recorded there as the recorder would, now)
                dev = run.device
                self._draw_there(dev.sim.z.tobytes(), dev.params["marker_exaggeration"],
                                 dev.stamp_ns(now), now)
            return
        run.sim_node.publish_all(run.device.markers(now))

    def batch(self, first: int, period: int, count: int) -> None:
        """``count`` ticks from ``first`` every ``period`` [ns], nothing else due on the bus
        in between: each as :meth:`tick` (and what it publishes delivered) as the bus would
        fire it; a stretch of _STRETCH or more kept in the ledger and recorded at its end
        (or before a message is published). It stops after a tick that added a timer."""
        run = self.run
        bus, dev, stretch = run.bus, run.device, count >= _STRETCH
        ledger = self.ledger if stretch else None
        numbers, wiring, timers = self.numbers, self.wiring, bus._timers
        size, now, numeric = len(timers), first, 0
        bus._delivering = True             # (what a tick publishes waits for its end)
        try:
            for _ in range(count):
                bus.now_ns = now
                if numbers is not None and bus.wiring == wiring and \
                        (dev.grip is None or not dev.sim.placed):    # (numeric(), inline)
                    numeric += 1
                    numbers(now, stretch)
                else:
                    if ledger is not None:
                        ledger.flush()
                    run.sim_node.publish_all(dev.on_timer(now))
                if bus._pending:
                    if ledger is not None:
                        ledger.flush()
                    bus._deliver()
                    bus._delivering = True
                if len(timers) != size:
                    break
                now += period
        finally:
            bus._delivering = False
            self.numeric_ticks += numeric
            if ledger is not None:
                ledger.flush()

    def _prepare(self):
        """The numeric tick; the recorder learns its topics' layouts from messages the
        nodes' own builders make of test numbers, and the rows this module makes of the
        same numbers must be their values (else None: the message path)."""
        run, dev = self.run, self.run.device
        name, meas, c = run.sim_node.resolve, dev.measured, run.controller
        cmd = c.params["command_topic"] if c is not None else None
        topics = ["joint_states", "point_c", "point_c_measured"] + \
            (["strain"] if meas.strain_layout is not None else [])
        if run.recorder is None:
            self.ledger = SampleLedger(run, topics, cmd, None, (None, None))
            return self._numbers(topics, None, None, cmd)
        if any(name(t) not in run.recorder.topics for t in topics + ([cmd] if cmd else [])):
            return None                         # (a recorder of other topics)
        bag = run.recorder.writer
        probes = probe_sample(dev)
        if cmd:
            data = [0.25 * (i + 1) for i in range(dev.n_act)]
            probes.append((cmd, c.command_message(data), data))
        heads = {}                              # the constants before a multiarray's data
        for topic, msg, row in probes:
            layout = bag.learn(name(topic), msg)
            head = layout.head(msg, row) if layout is not None else None
            if head is None or (topic not in ("strain", cmd) and len(head)):
                return None                     # a message shape this module does not know
            heads[topic] = head
        # a sample's rows alone, and with the command that answers it: one write a tick
        full = [name(t) for t in topics]
        writers = (bag.rows_writer(full), bag.rows_writer(full + [name(cmd)]) if cmd else None)
        heads = (heads.get("strain"), heads.get(cmd))
        self.ledger = SampleLedger(run, topics, cmd,
                                   bag.block_writer(full + ([name(cmd)] if cmd else [])),
                                   heads)
        self._writing = (topics, writers, heads, cmd)
        return self._numbers(topics, writers, heads, cmd)

    # -- a run's second process (flexgripper.standalone_offload) ------------------------
    def targets(self) -> dict:
        """What the bag's part of a numeric sample calls, by name, for a second process to
        make (nothing without a recording by numbers)."""
        if self.numbers is None or self._writing is None:
            return {}
        w_sample, w_answered = self._writing[1]
        out = {"tick.sample": w_sample, "tick.answered": w_answered,
               "ledger.record": self.ledger.record}
        if self._records_markers():
            dev, bag, topic = self.run.device, self.run.recorder.writer, self._markers

            def markers(z: bytes, scale: float, stamp: int, now: int) -> None:
                data = dev.free_markers(np.frombuffer(z), scale, stamp)
                bag.write_cdr(topic, data, now, now)
            out["tick.markers"] = markers
        return out

    def _records_markers(self) -> bool:
        return self._markers in self.run.recorder.topics

    def hand_off(self, offload) -> None:
        """From now on the bag's part of each sample is handed to ``offload``'s process,
        which holds the writers of :meth:`targets`."""
        if self.numbers is None or self._writing is None:
            return
        topics, _, heads, cmd = self._writing

        def handed(name):
            return lambda *args: offload.call(name, *args)
        self.ledger.record = handed("ledger.record")
        if self._records_markers():                          # (targets() gave it there)
            self._draw_there = handed("tick.markers")
        self.numbers = self._numbers(topics, (handed("tick.sample"), handed("tick.answered")),
                                     heads, cmd)

    def _numbers(self, topics, writers, heads, cmd):
        """``tick(now_ns, stretch)``: what the message path does for one sample, on
        numbers (the order of the bus: each message recorded, logged, then taken by its
        subscriber); the run's log takes it from the ledger, and so do the bag's rows in a
        ``stretch`` (else they are written now)."""
        run = self.run
        dev, c, sim, ledger = run.device, run.controller, run.device.sim, self.ledger
        meas, published = dev.measured, run.bus.published
        axis, rest = run.controlled.axis, run.controlled.rest
        full = [run.sim_node.resolve(t) for t in topics]
        cmd_full = run.sim_node.resolve(cmd) if cmd else None
        truth = c is not None and c.params["feedback"] == "point_c"
        apply = dev.command_values
        w_sample = w_answered = None
        if writers is not None:
            w_sample, w_answered = writers
            strain_head, cmd_head = heads

        nj, rest_xy = len(dev.names), dev.rest_xy
        listeners = run.command_listeners
        direct = dev.driver is None           # (else the listeners hear the driver's forces)

        def tick(now: int, stretch) -> None:
            stamp = dev.tick(now)
            y = dev.sample_values(stamp)
            d, strain = meas.read(sim.time, y)
            t = stamp * 1e-9
            true = sample_axis(rest_xy, y, nj, axis) - rest
            read = reading_axis(rest_xy, d, axis) - rest
            ledger.sample(stamp, y, d, strain, true, read, stretch)
            rows = None
            if not stretch:                # (else recorded with the stretch's)
                for name in full:          # (published, then delivered: the bus's order)
                    published[name] = published.get(name, 0) + 1
                if w_sample is not None:
                    js, pc, pm = sample_rows(dev, y, divmod(stamp, 1_000_000_000), d)
                    rows = [js, pc, pm] if strain is None else \
                        [js, pc, pm, strain_head + array("d", strain)]
            data = None
            try:
                if c is not None:
                    c.take(stamp, true if truth else read, now)
                    data = c.command(now)
            finally:                       # no command (or the controller raised): the
                if rows is not None and data is None:   # sample alone
                    w_sample(rows, now, now)
            if data is None:
                return
            values = array("d", data)
            finite = all(map(math.isfinite, values))    # (what the run's collector logs)
            ledger.command(stamp, values, stretch, finite)
            if not stretch:
                published[cmd_full] = published.get(cmd_full, 0) + 1
                if rows is not None:       # (the sample's rows and the command's, in order)
                    rows.append(cmd_head + values)
                    w_answered(rows, now, now)
            if finite and direct:
                for f in listeners:
                    f(t, values)
            apply(data, cmd, now)          # (a list the controller made: copied there)
        return tick
