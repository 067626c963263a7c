"""The bag's metadata: rosbag2's ``metadata.yaml`` (BagMetadata version 9, in yaml-cpp's
block style) and the run configuration record sealed with its own checksum."""

from __future__ import annotations

import re
from collections.abc import Mapping

import yaml

from ..msgs import type_hash

__all__ = ["METADATA_VERSION", "ROS_DISTRO", "RUN_METADATA_NAME", "RUN_METADATA_CHECKSUM",
           "ROSBAG2_METADATA_NAME", "MAX_TIME_NS", "run_metadata_checksum", "dump_yaml",
           "bag_metadata"]

METADATA_VERSION = 9             # rosbag2_storage BagMetadata::version in Jazzy
ROS_DISTRO = "jazzy"             # the message layouts and metadata format we write
RUN_METADATA_NAME = "flexgripper"
#: the run metadata's own checksum (MCAP has no CRC on records outside chunks): SHA-256 of
#: the JSON of every other key, sorted
RUN_METADATA_CHECKSUM = "sha256"
ROSBAG2_METADATA_NAME = "rosbag2"
MAX_TIME_NS = 2**63 - 1          # rosbag2's starting_time before the first message


def run_metadata_checksum(run: Mapping[str, str]) -> str:
    """The SHA-256 that seals a run metadata record: of the JSON of its other keys."""
    import hashlib
    import json

    body = {k: v for k, v in run.items() if k != RUN_METADATA_CHECKSUM}
    return hashlib.sha256(json.dumps(body, sort_keys=True).encode()).hexdigest()


def _sealed(run: Mapping[str, str]) -> dict:
    return {**run, RUN_METADATA_CHECKSUM: run_metadata_checksum(run)}


# --------------------------------------------------------------------------------------------
# YAML in yaml-cpp's block style (what rosbag2 emits): sequences indented under their key,
# empty strings as "", no value as ~.

class _Dumper(yaml.SafeDumper):
    def increase_indent(self, flow=False, indentless=False):
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data):     # repeated QoS durations: written out, no &anchors
        return True


def _str(dumper, value):
    return dumper.represent_scalar("tag:yaml.org,2002:str", value,
                                   style='"' if value == "" else None)


_Dumper.add_representer(str, _str)
_Dumper.add_representer(type(None),
                        lambda d, _: d.represent_scalar("tag:yaml.org,2002:null", "~"))


class _Slot:
    """A number of metadata.yaml left open in its text (see _MetadataText)."""

    def __init__(self, key: str):
        self.key = key


_Dumper.add_representer(_Slot, lambda d, v: d.represent_scalar("tag:yaml.org,2002:str",
                                                               f"_slot_{v.key}_"))


class _MetadataText:
    """metadata.yaml with its numbers left open: dumped once per set of topics (YAML costs
    milliseconds, and the file is rewritten with every chunk), then only filled in."""

    def __init__(self, file_name: str, topics: list, custom_data):
        keys = ["duration", "start", "total"] + [f"n{i}" for i in range(len(topics))]
        doc = _metadata_doc(file_name, topics, {k: _Slot(k) for k in keys}, custom_data)
        pieces = re.split(r"_slot_([a-z0-9]+)_",
                          dump_yaml({"rosbag2_bagfile_information": doc}) + "\n")
        self._parts, self._keys = pieces[0::2], pieces[1::2]

    def fill(self, numbers: Mapping) -> str:
        out = [self._parts[0]]
        for key, part in zip(self._keys, self._parts[1:]):
            out += (str(numbers[key]), part)
        return "".join(out)


def dump_yaml(data) -> str:
    """``data`` as block-style YAML without a trailing newline (yaml-cpp's YAML::Dump)."""
    return yaml.dump(data, Dumper=_Dumper, default_flow_style=False, sort_keys=False,
                     allow_unicode=True, width=10**9).rstrip("\n")


def _topic_metadata(name, cls, profiles) -> dict:
    return {"name": name, "type": cls.ROS_TYPE, "serialization_format": "cdr",
            "offered_qos_profiles": profiles, "type_description_hash": type_hash(cls)}


def bag_metadata(file_name: str, topics: list, counts: Mapping, start_ns: int | None,
                 end_ns: int | None, custom_data: Mapping | None) -> dict:
    """rosbag2_storage BagMetadata (version 9) as yaml.hpp encodes it, keys in its order.

    ``topics``: (name, class, qos profiles) in creation order; ``counts``: name -> messages.
    With no message, starting_time is int64 max and duration 0, as rosbag2 writes it.
    """
    return _metadata_doc(file_name, topics, _numbers(topics, counts, start_ns, end_ns),
                         custom_data)


def _numbers(topics: list, counts: Mapping, start_ns, end_ns) -> dict:
    """The numbers of a bag's metadata: its duration, start, message count, and each
    topic's (``n0``, ``n1``... in creation order)."""
    out = {"duration": 0 if start_ns is None else end_ns - start_ns,
           "start": MAX_TIME_NS if start_ns is None else start_ns,
           "total": sum(counts.values())}
    out.update({f"n{i}": counts.get(t[0], 0) for i, t in enumerate(topics)})
    return out


def _metadata_doc(file_name: str, topics: list, num: Mapping, custom_data) -> dict:
    duration, start, total = num["duration"], num["start"], num["total"]
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": [
            {"topic_metadata": _topic_metadata(n, c, q), "message_count": num[f"n{i}"]}
            for i, (n, c, q) in enumerate(topics)],
        "compression_format": "",        # rosbag2_compression (file/message): not used;
        "compression_mode": "",          # MCAP chunk compression is internal to the storage
        "relative_file_paths": [file_name],
        "files": [{"path": file_name,
                   "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration},
                   "message_count": total}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ROS_DISTRO,
    }
