"""What the device's sensors publish with each sample: ``point_c_measured`` and ``strain``
(see :mod:`flexgripper.sensing.instruments` for what they hold)."""

from __future__ import annotations

import math
from array import array

from .. import msgs as _our_msgs
from ..sensing import Instruments, SensorsSpec
from . import diag
from .samples import _set, plain_pose_stamped

__all__ = ["Measurements"]


class Measurements:
    """The device's instruments and their messages, in the transport's ``msgs``."""

    def __init__(self, model, params: dict, msgs, frame: str, rest_xy):
        self.instruments = Instruments(model, model.spec.sensors or SensorsSpec(),
                                       params["noise_seed"], ideal=params["sensors"] == "ideal")
        self.msgs, self.frame, self.rest_xy = msgs, frame, rest_xy
        self.axis = self.instruments.axis
        self.plain = msgs is _our_msgs
        self.last = None                  # (displacement, strains) of the newest sample
        names = self.instruments.gauge_names
        self.strain_layout = None
        if names:
            dim = msgs.MultiArrayDimension()
            dim.label, dim.size, dim.stride = ",".join(names), len(names), len(names)
            self.strain_layout = msgs.MultiArrayLayout()
            self.strain_layout.dim = [dim]

    @property
    def topics(self) -> tuple:
        return ("point_c_measured",) + (("strain",) if self.strain_layout is not None else ())

    def reset(self) -> None:
        self.instruments.reset()

    def read(self, t: float, values) -> tuple:
        """(displacement, strains or None) the sensors read of one sample (see
        :meth:`messages`)."""
        self.last = self.instruments.read(t, values)
        return self.last

    def pose(self, d: float) -> tuple:
        """(x, y, qz, qw) of ``point_c_measured`` for the reading d: the rest pose of point
        C, d added along the controlled axis."""
        x, y = self.rest_xy
        th = 0.0
        if self.axis == 0:
            x = x + d
        elif self.axis == 1:
            y = y + d
        else:
            th = d
        return x, y, math.sin(0.5 * th), math.cos(0.5 * th)

    def messages(self, t: float, values, sec: int, nanosec: int) -> list:
        """[(topic, msg)] of one sample: ``values`` in sample_map's order, t the device's
        simulated time [s] (what bias drifts with), (sec, nanosec) the sample's stamp."""
        d, strain = self.read(t, values)
        return self.messages_of(d, strain, sec, nanosec)

    def messages_of(self, d: float, strain, sec: int, nanosec: int) -> list:
        """[(topic, msg)] of the readings d (and strain) stamped (sec, nanosec)."""
        x, y, qz, qw = self.pose(d)
        if self.plain:
            pose = plain_pose_stamped(self.frame, x, y, qz, qw, sec, nanosec)
        else:
            pose = self.msgs.PoseStamped()
            pose.header.frame_id = self.frame
            _set(pose.header.stamp, "sec", sec)
            _set(pose.header.stamp, "nanosec", nanosec)
            p, q = pose.pose.position, pose.pose.orientation
            _set(p, "x", x)
            _set(p, "y", y)
            _set(q, "z", qz)
            _set(q, "w", qw)
        out = [("point_c_measured", pose)]
        if strain is not None:
            msg = self.msgs.Float64MultiArray()
            msg.layout = self.strain_layout
            _set(msg, "data", array("d", strain))
            out.append(("strain", msg))
        return out

    def status(self, make):
        """The ``sensors`` diagnostics status, by ``make(level, message, values)``: each
        channel's resolution (RMS of a reading at rest) and the samples it read out of its
        range (WARN once there is one)."""
        ins = self.instruments
        chans = [("displacement", ins.displacement, 0)]
        if ins.strain is not None:
            chans += [(f"strain_{g}", ins.strain, i) for i, g in enumerate(ins.gauge_names)]
        values, over = [], []
        for name, chain, i in chans:
            values += [(name + diag.RESOLUTION, 0.0 if ins.ideal else float(chain.resolution[i])),
                       (name + diag.OUT_OF_RANGE, float(chain.out_of_range[i]))]
            if chain.out_of_range[i]:
                over.append(name)
        values += [("model", "ideal" if ins.ideal else "modelled"),
                   (diag.NOISE_SEED, float(ins.displacement.seed[0]))]
        S = self.msgs.DiagnosticStatus
        if over:
            return make(S.WARN, f"out of range (clipped): {', '.join(over)}", values)
        return make(S.OK, "ideal: readings are the truth" if ins.ideal else "ok", values)
