"""rosbag2-compatible MCAP bags without rosbag2: write raw CDR, read, inspect, recover.

This module re-exports the public names of (split the way rosbags splits its rosbag2 package):
- `bag_schema`: message definitions (.msg text), RIHS01 type hashes, QoS as rosbag2 writes it, BagError;
- `bag_writer`: BagWriter;
- `bag_reader`: BagReader, BagMessage, read_messages, read_decoded, decode, message_class;
- `bag_info`: info, format_info, recover.

Layout written (what rosbag2's MCAP storage plugin writes, metadata version 9):
- header profile "ros2", library "tsr_msgs_py.bag ...";
- one schema per type, name "pkg/msg/Type", encoding "ros2msg", data = the type's .msg text followed,
  for each dependency once (depth first), by a line of 80 '=', "MSG: pkg/Type" and that text;
- one channel per topic, message encoding "cdr", metadata "offered_qos_profiles" (YAML list of
  QoS dicts) and "topic_type_hash" (RIHS01_..., when the installed type description has it);
- messages: logTime = receive time (never below the previous message's logTime in file order),
  publishTime = send time [ns];
- zstd-compressed chunks (each chunk is flushed to the OS when complete, so a killed writer
  leaves its completed chunks readable);
- on close, a metadata record "rosbag2" with key "serialized_metadata" (YAML of the bag info),
  any extra records (the recorder's "tsr_recorder": received / lost counts per topic),
  then the summary (statistics, chunk indexes) and footer.

No rclpy node is needed here; `decode` imports rclpy lazily.
"""
from __future__ import annotations

from .bag_info import format_info, info, recover
from .bag_reader import BagMessage, BagReader, check_bag_file, decode, message_class, read_decoded, read_messages
from .bag_schema import (DEFAULT_CHUNK_SIZE, BagError, message_definition, normalize_type, qos_profiles, qos_to_dict,
                         type_hash)
from .bag_writer import BagWriter, TopicInfo

__all__ = ["BagError", "BagWriter", "BagReader", "BagMessage", "TopicInfo", "read_messages", "read_decoded", "decode",
           "message_class", "check_bag_file", "info", "format_info", "recover", "message_definition", "type_hash",
           "qos_profiles", "qos_to_dict", "normalize_type", "DEFAULT_CHUNK_SIZE"]
