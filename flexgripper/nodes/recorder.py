"""Recorder node logic: every message on the chosen topics into a rosbag2 bag (MCAP).

In standalone mode it listens to the bus and encodes our message objects; under ROS it
receives the serialized CDR bytes (no decoding) and writes them as they came. Log time is
the time of reception, publish time the time of publication (both the bus time
standalone). The run's configuration (mechanism file, parameters, package version) goes into
the bag as MCAP metadata.
"""

from __future__ import annotations

import json
import time as _time

from .. import __version__
from ..msgs import message_class
from ..recording import BagWriter
from ..recording.description import device_metadata
from .topics import topic_qos, topic_type

__all__ = ["RecorderNode", "default_bag_name", "run_metadata", "device_metadata"]


def default_bag_name() -> str:
    return _time.strftime("flexgripper_%Y%m%d_%H%M%S")


def run_metadata(mechanism_text: str, parameters: dict, **extra) -> dict:
    """The configuration a run can be reproduced from, as MCAP metadata (strings)."""
    out = {"mechanism": mechanism_text,
           "parameters": json.dumps(parameters, sort_keys=True, default=str),
           "package_version": __version__}
    out.update({k: v if isinstance(v, str) else json.dumps(v, default=str)
                for k, v in extra.items()})
    return out


class RecorderNode:
    def __init__(self, bag_dir, topics, metadata: dict, compression="zstd",
                 chunk_size=1 << 20, overwrite=False):
        """``topics``: fully qualified names whose type and QoS are in nodes.topics."""
        self.writer = BagWriter(bag_dir, metadata=metadata, compression=compression,
                                chunk_size=chunk_size, overwrite=overwrite)
        self.topics = set()
        for name in topics:
            self.writer.add_topic(name, message_class(topic_type(name)), qos=[topic_qos(name)])
            self.topics.add(name)
        self.path = self.writer.path

    def on_message(self, topic: str, msg, now_ns: int) -> None:
        """A message object, or its CDR bytes (what a node published as bytes)."""
        if topic not in self.topics:
            return
        if isinstance(msg, (bytes, bytearray)):
            self.writer.write_cdr(topic, bytes(msg), now_ns, now_ns)
        else:
            self.writer.write(topic, msg, now_ns, now_ns)
            if topic.endswith("/device_description"):
                self.writer.update_run_metadata(device_metadata(msg.data))

    def on_serialized(self, topic: str, data: bytes, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        self.writer.write_cdr(topic, data, log_time_ns, publish_time_ns)
        if topic.endswith("/device_description"):
            from ..msgs import String, from_cdr

            try:
                text = from_cdr(String, bytes(data)).data
            except Exception as exc:  # noqa: BLE001 -- reported in the bag, not fatal
                text = f"!!undecodable {exc}"
            self.writer.update_run_metadata(device_metadata(text))

    def close(self) -> None:
        self.writer.close()
