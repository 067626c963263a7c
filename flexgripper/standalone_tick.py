"""The device's sample on the in-process bus as numbers: one sample's whole traffic
(joint_states, point_c, point_c_measured, strain, and the controller's command in reply)
without a message object.

Why: on the bus a sample's messages exist only to be taken apart again, by the recorder
(into its layout's values), by the run's log and by the controller (one number each). At
1 kHz, building, delivering and taking apart five messages a sample was most of a run's
time. Here the device's, the controller's and the recorder's own logic run in the order the
bus runs them, on the numbers the messages would hold, so the bag, the run's log and every
node's state are the message path's, bit for bit (test_standalone checks both paths).

It serves only where the bus would do nothing else with those messages: no lockstep, no
object placed between the jaws, a controller that answers each sample on force_command or
voltage_command, and no subscriber or listener but the run's own. Anything else, and the
first sample (from which the recorder learns each topic's layout, and this module checks its
rows against those very messages), takes the message path.
"""

from __future__ import annotations

from array import array

from . import msgs
from .nodes.pose import axis_value
from .nodes.samples import point_pose

__all__ = ["SampleTick"]

_COMMANDS = ("force_command", "voltage_command")


class SampleTick:
    """The device's publish timer of a :class:`~flexgripper.standalone.Standalone`:
    ``tick(now_ns)`` publishes one sample, by numbers where it can (see the module)."""

    def __init__(self, run):
        self.run = run
        dev, c = run.device, run.controller
        self.eligible = (dev.gate is None and not dev.fixed and dev.clock_mode == "external"
                         and (c is None or (
                             c.params["trigger"] == "point_c"
                             and c.params["command_topic"] in _COMMANDS
                             and c.params["feedback"] in ("point_c", "point_c_measured"))))
        self.wiring = run.bus.wiring       # the run's own subscribers and listeners
        self.numbers = None                # the numeric tick, once learnt
        self.numeric_ticks = 0

    def tick(self, now_ns: int) -> None:
        run = self.run
        free = run.device.grip is None or not run.device.sim.placed
        if self.numbers is not None and free and run.bus.wiring == self.wiring:
            self.numeric_ticks += 1
            return self.numbers(now_ns)
        items = run.device.on_timer(now_ns)
        run.sim_node.publish_all(items)
        if self.eligible and self.numbers is None and free and run.bus.wiring == self.wiring:
            self.numbers = self._learn(items)

    def _learn(self, items):
        """The numeric tick, once the recorder knows every layout and the rows are what the
        message path's ``items`` hold; None until then (for good if they never can be)."""
        run, dev = self.run, self.run.device
        name, meas = run.sim_node.resolve, dev.measured
        topics = ["joint_states", "point_c", "point_c_measured"] + \
            (["strain"] if meas.strain_layout is not None else [])
        if [t for t, _ in items] != topics:
            self.eligible = False
            return None
        c = run.controller
        cmd = c.params["command_topic"] if c is not None else None
        if run.recorder is None:
            return self._numbers(topics, None, None, cmd)
        bag = run.recorder.writer
        writers = [bag.row_writer(name(t)) for t in topics + ([cmd] if cmd else [])]
        if None in writers:               # a layout not learnt yet (the first command)
            return None
        rows = _sample_rows(dev, dev.values, dev.stamp, meas.last[0])
        heads = [_head(bag.layout(name("strain")), meas.strain_layout, meas.last[1])
                 if "strain" in topics else array("d"),
                 _head(bag.layout(name(cmd)), None, [0.5] * dev.n_act) if cmd else array("d")]
        if None in heads or any(bag.layout(name(t)).values(msg) != tuple(row)
                                for (t, msg), row in zip(items, rows)):
            self.eligible = False          # a message shape this module does not know
            return None
        return self._numbers(topics, writers, heads, cmd)

    def _numbers(self, topics, writers, heads, cmd):
        """``tick(now_ns)``: what the message path does for one sample, on numbers (the
        order of the bus: each message recorded, logged, then taken by its subscriber)."""
        run = self.run
        dev, c, log, sim = run.device, run.controller, run.log, run.device.sim
        meas, published = dev.measured, run.bus.published
        axis, rest = run.controlled.axis, run.controlled.rest
        full = [run.sim_node.resolve(t) for t in topics]
        cmd_full = run.sim_node.resolve(cmd) if cmd else None
        truth = c is not None and c.params["feedback"] == "point_c"
        on_command, apply = run._on_command, dev.command_values
        if writers is not None:
            w_js, w_pc, w_meas = writers[:3]
            w_strain = writers[3] if len(topics) == 4 else None
            w_cmd = writers[-1] if cmd else None
            strain_head, cmd_head = heads

        def tick(now: int) -> None:
            stamp = dev.tick(now)
            y = dev.sample_values(stamp)
            d, strain = meas.read(sim.time, y)
            js, pc, pm = _sample_rows(dev, y, divmod(stamp, 1_000_000_000), d)
            if writers is not None:
                if not (w_js(js, now, now) and w_pc(pc, now, now) and w_meas(pm, now, now)
                        and (w_strain is None or w_strain(strain_head + array("d", strain),
                                                          now, now))):
                    raise RuntimeError("a sample's row does not fit its topic's layout")
            for t in full:
                published[t] += 1
            t = stamp * 1e-9
            true = axis_value(pc[2], pc[3], pc[7], pc[8], axis) - rest
            read = axis_value(pm[2], pm[3], pm[7], pm[8], axis) - rest
            log.sample(t, true)
            log.measured(t, read)
            if c is None:
                return
            c.take(stamp, true if truth else read)
            data = c.command(now)
            if data is None:
                return
            values = array("d", data)
            if writers is not None and not w_cmd(cmd_head + values, now, now):
                raise RuntimeError("a command's row does not fit its topic's layout")
            published[cmd_full] += 1
            on_command(values, now)
            apply(list(values), cmd, now)
        return tick


def _sample_rows(dev, values, stamp, d) -> tuple:
    """The layout values of joint_states, point_c and point_c_measured of a sample:
    ``values`` in sample_map's order, ``stamp`` (sec, nanosec), d the displacement sensor's
    reading."""
    sec, nanosec = stamp
    n = len(dev.names)
    js = array("d", stamp)
    js.extend(values[:3 * n])
    x, y, qz, qw = point_pose(dev.rest_xy, values, n)
    mx, my, mqz, mqw = dev.measured.pose(d)
    return (js, (sec, nanosec, x, y, 0.0, 0.0, 0.0, qz, qw),
            (sec, nanosec, mx, my, 0.0, 0.0, 0.0, mqz, mqw))


def _head(layout, dims, data) -> array | None:
    """The values a Float64MultiArray of ``layout`` (with the dimensions ``dims``) holds
    before its ``data``: its dimensions' sizes and strides and its data offset; None if
    such a message is not of that layout."""
    m = msgs.Float64MultiArray()
    if dims is not None:
        m.layout = dims
    m.data = array("d", data)
    if layout is None or not layout.fits(m):
        return None
    values, k = layout.values(m), len(data)
    if tuple(values[len(values) - k:]) != tuple(m.data):
        return None
    return array("d", values[:len(values) - k])
