"""``ros2 run flexgripper recorder_node``: the gripper's topics into a rosbag2 bag (MCAP).

Subscribes to each topic in ``topics`` with the QoS its publisher offers (the table in
flexgripper.nodes.topics), receives the serialized CDR bytes (``raw=True``: nothing is
decoded) and writes them with the time of reception as log time. The bag is a rosbag2
folder (metadata.yaml + .mcap) that ``ros2 bag info/play`` open; a clean stop (Ctrl-C,
SIGTERM) writes its summary and index, a killed recorder loses at most the last chunk.
The mechanism file and the parameters of the run go into the bag as MCAP metadata.
"""

from __future__ import annotations

import sys
from pathlib import Path

from rclpy.node import Node

from ..errors import InputError
from ..nodes.params import RECORDER_PARAMS
from ..nodes.recorder import RecorderNode as RecorderLogic
from ..nodes.recorder import default_bag_name, run_metadata
from ..nodes.topics import NAMESPACE, RECORDER_NODE, TOPICS
from ..paths import resolve_mechanism
from .common import declare, main_for, qos_for, topic_class
from .intake import Intake

__all__ = ["RecorderRosNode", "main"]

#: messages the recorder's subscriptions queue while it writes a chunk (the publishers' own
#: depth, 5 for point_c, would lose samples of a 1 kHz device during a chunk's compression)
RECEIVE_DEPTH = 1000


class RecorderRosNode(Node):
    def __init__(self, **kwargs):
        super().__init__(RECORDER_NODE, namespace=kwargs.pop("namespace", NAMESPACE), **kwargs)
        params = declare(self, RECORDER_PARAMS)
        self.declare_parameter("mechanism", "")
        mech = self.get_parameter("mechanism").value
        mech_text = ""
        try:
            mech_text = Path(resolve_mechanism(mech or "gripper")).read_text(encoding="utf-8")
        except (OSError, InputError):
            pass
        names = []
        for t in params["topics"]:
            full = self.resolve_topic_name(t)
            key = t if t in TOPICS else t.rsplit("/", 1)[-1]
            if key not in TOPICS:
                raise InputError([f"topics: {t!r} is not a topic of the gripper interface "
                                  f"({', '.join(TOPICS)})"])
            names.append((full, key))
        self.closed = False
        bag = params["bag"] or default_bag_name()
        self.logic = RecorderLogic(bag, [full for full, _ in names],
                                   run_metadata(mech_text, params, mode="ros",
                                                node=self.get_fully_qualified_name()),
                                   compression=params["compression"],
                                   chunk_size=params["chunk_size"])
        # every message on a thread of its own (flexgripper.ros.intake: at 1 kHz the
        # executor's wake per message took most of a core)
        self.intake = Intake(self, "recorder")
        for full, key in names:
            qos = qos_for(key)
            qos.depth = max(qos.depth, RECEIVE_DEPTH)
            self.intake.subscribe(topic_class(key), full, self._writer(full), qos, raw=True,
                                  with_info=True)
        self.intake.start()
        self.get_logger().info(f"recording {', '.join(f for f, _ in names)} to {bag}")

    def _writer(self, topic):
        def write(data: bytes, info):
            if self.closed:                # messages still in flight after close()
                return
            # log time: reception on this node's clock (as rosbag2); publish time: the
            # publisher's source timestamp from the middleware
            now = self.get_clock().now().nanoseconds
            self.logic.on_serialized(topic, data, now, int(info.get("source_timestamp", now)))
        return write

    def close(self):
        if self.closed:
            return
        self.intake.stop()                 # (no message is written while the bag closes)
        self.closed = True
        self.logic.close()
        self.get_logger().info(f"closed the bag {self.logic.path}")

    def destroy_node(self):
        self.intake.stop()                 # (its thread waits on the subscriptions)
        return super().destroy_node()


def main(args=None) -> int:
    return main_for(RecorderRosNode, "recorder_node", args, cleanup="close")


if __name__ == "__main__":
    sys.exit(main())
