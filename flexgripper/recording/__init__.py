"""Recording: flexgripper messages to rosbag2 bags (MCAP storage) and back.

- :class:`BagWriter` (``bag.py``): a bag folder that ``ros2 bag info`` / ``ros2 bag play``
  open, written so that a killed recorder loses at most one chunk.
- :class:`BagReader` (``reader.py``): streams any ROS 2 MCAP recording, ours or one made by
  ``ros2 bag record -s mcap``, including files cut short; :func:`summarize` describes one.
- :class:`Timeline` (``timeline.py``): when a recording's samples, commands and setpoints
  happened on the device's clock; :class:`Clock` dates them one message at a time.
"""

from .bag import QOS_PRESETS, BagWriter, qos_profiles
from .reader import BagMessage, BagReader, BagSummary, TopicSummary, summarize
from .timeline import Clock, Timeline, build_timeline

__all__ = ["BagWriter", "QOS_PRESETS", "qos_profiles", "BagReader", "BagMessage",
           "BagSummary", "TopicSummary", "summarize", "Clock", "Timeline", "build_timeline"]
