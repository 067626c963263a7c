"""The sim node's sample as CDR bytes: joint_states, point_c, point_c_measured and strain
published as serialised messages, not as rclpy message objects.

Why: filling four rclpy messages and having rclpy convert and serialise them cost about
30 us of the node's 41 us tick at 1 kHz (``benchmarks/sim_tick.py --ros``); rclpy
publishes bytes as they are. The bytes are each topic's learnt layout
(:class:`flexgripper.recording.layout.Layout`, the recorder's) packed with the sample's
numbers (:func:`flexgripper.nodes.samples.sample_rows`).

Checked, not assumed: before the first tick, the device's own builders make each message
of test numbers as rclpy messages, rclpy serialises them, and the layouts are learnt from
those bytes; the bytes this module packs of the same numbers must be rclpy's to the byte,
or the node keeps publishing message objects. It serves only where the device would
publish nothing else with the sample: no lockstep gate, no /clock of its own, no object
between the jaws (which adds its topics; a tick with one placed takes the message path).
"""

from __future__ import annotations

from array import array

from rclpy.serialization import serialize_message

from .. import msgs
from ..nodes.samples import probe_sample, sample_rows
from ..nodes.topics import topic_type
from ..recording.layout import Layout

__all__ = ["SampleBytes"]


class SampleBytes:
    """``tick(now_ns)``: [(topic, bytes)] of the device's sample, what ``on_timer`` would
    publish as messages, or None when the device is not one this module serves (then
    ``self.tick`` is None from the start)."""

    def __init__(self, dev):
        self.dev = dev
        eligible = dev.gate is None and not dev.fixed and dev.clock_mode == "external"
        self.tick = self._prepare() if eligible else None

    def _prepare(self):
        """The tick, once the packed bytes of test numbers are rclpy's own (else None)."""
        packers, strain_head = {}, None
        for topic, msg, row in probe_sample(self.dev):
            data = serialize_message(msg)
            ours = msgs.from_cdr(topic_type(topic), data)
            layout = Layout.learn(ours)
            head = layout.head(ours, row) if layout is not None else None
            if head is None or (topic != "strain" and len(head)):
                return None                # a shape this module does not know
            pack = layout.packer()
            if pack(head + array("d", row)) != data:
                return None                # (not rclpy's bytes)
            if topic == "strain":          # the constants before a multiarray's data
                strain_head = head
            packers[topic] = pack
        return self._ticker(packers, strain_head)

    def _ticker(self, packers, strain_head):
        dev, meas, sim = self.dev, self.dev.measured, self.dev.sim
        js_pack, pc_pack = packers["joint_states"], packers["point_c"]
        pm_pack, strain_pack = packers["point_c_measured"], packers.get("strain")

        def tick(now_ns: int) -> list:
            stamp = dev.tick(now_ns)
            y = dev.sample_values(stamp)
            d, strain = meas.read(sim.time, y)
            js, pc, pm = sample_rows(dev, y, dev.stamp, d)
            out = [("joint_states", js_pack(js)), ("point_c", pc_pack(pc)),
                   ("point_c_measured", pm_pack(pm))]
            if strain is not None:
                out.append(("strain", strain_pack(strain_head + array("d", strain))))
            return out
        return tick
