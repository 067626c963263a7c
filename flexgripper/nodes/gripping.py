"""The device's object: placing, releasing, pulling and removing it, and what it publishes.

The transport serves ``~/place_object``, ``~/release_object`` and ``~/remove_object``
(std_srvs/Trigger) with :meth:`Gripping.on_place` and the others, and subscribes
``object_pull`` (geometry_msgs/WrenchStamped: a force on the object [N], in gripper_base)
to :meth:`Gripping.on_pull`. ``place`` takes the object from the sim node's parameters:
``object`` (a preset, bead | cell, or the object's fields as a YAML mapping,
:mod:`flexgripper.contact.objects`) and ``object_position`` ([x, y] m; empty: the middle of
the jaws' gap). While an object is placed, every sample also publishes ``contact_<jaw>``
(geometry_msgs/WrenchStamped: the force on the object from that jaw, applied at the
contact point, as a wrench about gripper_base's origin [N, N m]) and ``object_pose``.
"""

from __future__ import annotations

import math

import numpy as np

from ..contact import ContactSimulator
from ..contact.objects import parse_object_text, parse_position_text, placed
from ..errors import InputError
from ..msgs import time_from_ns
from . import diag
from .topics import contact_topic

__all__ = ["Gripping", "OBJECT_KEYS"]

#: diagnostics keys of the object's status (part diag.CONTACT)
OBJECT_KEYS = ("grip_force", "touches", "slips", "crushed", "compression",
               "pressure_ratio", "jaw_yield_ratio", "friction_used", "events")


class Gripping:
    """The object part of a :class:`~flexgripper.nodes.device.DeviceNode`."""

    def __init__(self, device, sim: ContactSimulator):
        self.device, self.sim = device, sim
        self.topics = [contact_topic(j.name) for j in sim.jaws]

    def on_place(self) -> tuple[bool, str]:
        p = self.device.params
        try:
            obj = parse_object_text(p.get("object", "bead"), "object")
            pos = parse_position_text(p.get("object_position"), "object_position")
            if pos is not None:
                obj = placed(obj, pos)
            undo = self.device.added.fold(self.sim)
            try:
                self.sim.place(obj)
            except InputError:
                undo()
                raise
        except InputError as exc:
            return False, f"not placed: {exc}"
        st = self.sim.contact_state()
        return True, (f"placed {obj.name} at ({st.position[0]:.6g}, {st.position[1]:.6g}) m, "
                      f"{'held by its holder' if st.held else 'free'}")

    def on_release(self) -> tuple[bool, str]:
        if not self.sim.placed:
            return False, "no object is placed"
        self.sim.release()
        return True, "the holder let go of the object"

    def on_remove(self) -> tuple[bool, str]:
        if not self.sim.placed:
            return False, "no object is placed"
        self.sim.remove()
        return True, "object removed"

    def on_pull(self, msg) -> None:
        f = msg.wrench.force
        if not self.sim.placed:
            self.device.log("warn", "object_pull: no object is placed; ignored")
            return
        try:
            self.sim.set_pull([f.x, f.y])
        except InputError as exc:
            self.device.log("warn", f"object_pull refused: {exc}")

    def messages(self, stamp_ns: int) -> list:
        """contact_<jaw> and object_pose at a sample (nothing with no object)."""
        st = self.sim.contact_state()
        if st is None:
            return []
        m = self.device.msgs
        out = []
        for topic, j in zip(self.topics, st.jaws):
            w = m.WrenchStamped()
            time_from_ns(stamp_ns, out=w.header.stamp)
            w.header.frame_id = self.device.frame
            fx, fy = j.force
            w.wrench.force.x, w.wrench.force.y = float(fx), float(fy)
            w.wrench.torque.z = float(j.point[0] * fy - j.point[1] * fx)
            out.append((topic, w))
        pose = m.PoseStamped()
        time_from_ns(stamp_ns, out=pose.header.stamp)
        pose.header.frame_id = self.device.frame
        pose.pose.position.x, pose.pose.position.y = map(float, st.position)
        out.append(("object_pose", pose))
        return out

    def markers(self, stamp_ns: int, u, exaggeration: float):
        """A MarkerArray (namespace ``grip``) for RViz/Foxglove beside the mechanism's: the
        object, an arrow per jaw from its contact point (displaced with the drawing's
        exaggeration) along the force on the object, its length the force over the peak
        grip so far times 0.4 mm, and the grip force as text [mN]. None with no object."""
        st = self.sim.contact_state()
        if st is None:
            return None
        m, cm = self.device.msgs, self.sim.cm
        model = self.device.model
        items = []

        def marker(ident, kind, rgb):
            mk = m.Marker()
            time_from_ns(stamp_ns, out=mk.header.stamp)
            mk.header.frame_id = self.device.frame
            mk.ns, mk.id, mk.type, mk.action = "grip", ident, kind, m.Marker.ADD
            mk.pose.orientation.w = 1.0
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = rgb[0], rgb[1], rgb[2], 0.9
            return mk

        obj = marker(0, m.Marker.CUBE if cm.obj.shape == "box" else m.Marker.SPHERE,
                     (0.3, 0.7, 0.9))
        obj.pose.position.x, obj.pose.position.y = map(float, st.position)
        obj.scale.x, obj.scale.y = map(float, cm.obj.size)
        obj.scale.z = float(cm.obj.size[0])
        items.append(obj)
        scale = 0.4e-3 / max(self.sim.peak_grip, 1e-300)
        for k, (jaw, j) in enumerate(zip(self.sim.jaws, st.jaws)):
            ux, uy, th = (model.outputs[jaw.output] @ u)
            o = next(o.point for o in model.spec.outputs if o.name == jaw.output)
            P = np.asarray(j.point)
            moved = P + exaggeration * (np.array([ux, uy]) + th * np.array(
                [-(P - o)[1], (P - o)[0]]))
            arrow = marker(1 + k, m.Marker.ARROW, (0.85, 0.2, 0.1))
            a, b = m.Point(), m.Point()
            a.x, a.y = map(float, moved)
            b.x, b.y = map(float, moved + scale * np.asarray(j.force))
            arrow.points = [a, b]
            arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.03e-3, 0.08e-3, 0.1e-3
            items.append(arrow)
        text = marker(1 + len(st.jaws), m.Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0))
        text.pose.position.x = float(st.position[0])
        text.pose.position.y = float(st.position[1]) + float(cm.obj.size[1])
        text.scale.z = 0.15e-3
        text.text = (f"{st.object}: grip {st.grip_force * 1e3:.3g} mN"
                     + (" CRUSHED" if st.crushed else ""))
        items.append(text)
        arr = m.MarkerArray()
        arr.markers = items
        return arr

    def status(self, status) -> object | None:
        """The object's diagnostics status (None with no object): contact per jaw, grip
        force, impact peaks, touches, crush and the jaws' surface."""
        st = self.sim.contact_state()
        if st is None:
            return None
        S = self.device.msgs.DiagnosticStatus
        friction = st.friction_used
        if st.crushed:
            level, text = S.ERROR, f"{st.object} crushed"
        elif st.jaw_yield_ratio > 1.0:
            level, text = S.ERROR, (f"contact pressure {st.jaw_yield_ratio:.3g} x the jaws' "
                                    f"surface yield onset")
        elif friction > 1.0:
            level, text = S.WARN, (f"slipping: the grip holds {1.0 / friction:.3g} of the "
                                   f"tangential force")
        else:
            level, text = S.OK, (f"{st.object}: grip force {st.grip_force * 1e3:.4g} mN, "
                                 + ", ".join(f"{j.name} {j.state}" for j in st.jaws))
        values = [("object", st.object), ("held", diag.flag(st.held)),
                  ("grip_force", st.grip_force), ("touches", float(st.touches)),
                  ("slips", float(st.slips)), ("crushed", diag.flag(st.crushed)),
                  ("compression", st.compression), ("pressure_ratio", st.pressure_ratio),
                  ("jaw_yield_ratio", st.jaw_yield_ratio), ("friction_used", friction),
                  ("events", float(st.events)),
                  ("object_x", st.position[0]), ("object_y", st.position[1])]
        for j in st.jaws:
            values += [(f"{j.name}_state", j.state), (f"{j.name}_normal_force", j.normal),
                       (f"{j.name}_tangential_force", j.tangential),
                       (f"{j.name}_penetration", j.penetration),
                       (f"{j.name}_impact_peak", j.impact_peak),
                       (f"{j.name}_pressure", 0.0 if math.isnan(j.pressure) else j.pressure)]
        return status(diag.CONTACT, level, text, values)
