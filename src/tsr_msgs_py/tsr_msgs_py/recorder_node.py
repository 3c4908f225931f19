"""Bag recorder node: raw (CDR) subscriptions written through bag.BagWriter.

In-process use (the SIL runner):
    rec = BagRecorder("tsr_recorder", "run.mcap")          # default: every topic of topics.TOPIC_TYPES
    executor.add_node(rec); ...; rec.close(); rec.destroy_node()

Standalone: `python -m tsr_msgs_py.recorder_node --out run.mcap [--topics T ...] [--all]`;
SIGINT / SIGTERM finalize the file.

Loss is never silent: per topic the recorder counts received messages, gaps in the publishers' sequence
numbers and, on the grid topics (topics.GRID_TOPICS), gaps / duplicates / backward steps in the stamps
(recorder_stats). At close it writes them as the MCAP metadata record "tsr_recorder" and logs a warning
per topic with a problem; `tsr-bag record` also prints them on exit.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from typing import Iterable

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from . import topics as T
from .bag import DEFAULT_CHUNK_SIZE, BagWriter, message_class, normalize_type
from .cli_checks import OneLineParser, UsageError, check_out_file, fail, number
from .recorder_stats import METADATA_NAME, RecorderStats

ALL = "all"
# Hidden from 'all' mode: ROS housekeeping, not run data.
EXCLUDED_IN_ALL = ("/rosout", "/parameter_events")
# The recorder's queue per topic. Fast DDS caps any reader's queue at 5000 samples (default max_samples), and
# measured here: a keep-all (or keep-last > 5000) reader that overflows in-process stops receiving for good
# (the in-process path does not repair the gap: the rest of the run would be missing); a keep-last 5000 reader
# drops its oldest samples and goes on, and the drop shows as a sequence / stamp gap (recorder_stats). The
# publishers keep up to topics.LOCKSTEP_DEPTH unacknowledged samples for a recorder process that is stopped.
RECORD_DEPTH = 5000
# The standalone recorder (`tsr-bag record`) queues less: what it has received but not yet written is in RAM and
# lost to a kill -9. Its loss on kill -9 is at most this many messages per topic (a backlog it has only when it
# falls behind the publishers) plus the open chunk (BagWriter chunk_interval_s, 1 s of wall time, or chunk_size
# bytes, whichever closes it first); docs/bags.md. A stall of the recorder up to this depth loses nothing.
STANDALONE_QUEUE_DEPTH = 1000


def _recording_qos(offered: QoSProfile, depth: int = RECORD_DEPTH) -> QoSProfile:
    """Same reliability as offered, keep-last `depth` history; transient-local only for the latched topics
    (depth 1): the lockstep streams are offered transient-local for the peers' sake, and a volatile reader
    matches both their publishers and any volatile one (another tool's), and gets no replay of old history."""
    latched = offered.durability == DurabilityPolicy.TRANSIENT_LOCAL and offered.depth <= 1
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=offered.reliability,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def _adapt_to_publishers(infos, depth: int = RECORD_DEPTH) -> QoSProfile:
    """Like rosbag2: reliable / transient_local only if every publisher offers it."""
    rel = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
    tl = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if rel else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if tl else DurabilityPolicy.VOLATILE)


class BagRecorder(Node):
    """Record topics to a rosbag2-compatible MCAP file.

    topics: None -> the TSR topics (topics.TOPIC_TYPES); 'all' -> every topic found by periodic
    discovery (except /rosout, /parameter_events); or a list of names (TSR topics subscribe at once,
    others when discovery finds their type).
    logTime = receive time (rmw receive stamp, or the node clock with use_sim_time), publishTime =
    the publisher's source timestamp.
    """

    def __init__(self, node_name: str = "tsr_bag_recorder", path="tsr.mcap", topics: Iterable[str] | str | None = None,
                 compression: str = "zstd", chunk_size: int = DEFAULT_CHUNK_SIZE, discovery_period: float = 0.5,
                 queue_depth: int = RECORD_DEPTH, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.queue_depth = int(queue_depth)  # per-topic subscription history (messages received, not yet written)
        self.writer = BagWriter(path, compression=compression, chunk_size=chunk_size,
                                custom_data={"recorder": node_name})
        self.path = self.writer.path
        self._all = topics == ALL
        if topics is None:
            wanted = list(T.TOPIC_TYPES)
        elif self._all:
            wanted = []
        else:
            wanted = [topics] if isinstance(topics, str) else list(topics)
        self._wanted = wanted
        self._subs: dict[str, object] = {}
        self._publisher_count: dict[str, object] = {}
        self._use_sim = bool(self.get_parameter("use_sim_time").value)
        self._closed = False
        self.stats = RecorderStats(T.GRID_TOPICS)
        self.problems: list[str] = []  # set at close: one line per topic with lost / duplicate / backward messages
        for topic in wanted:
            if topic in T.TOPIC_TYPES:
                type_name, qos = T.TOPIC_TYPES[topic]
                self._subscribe(topic, type_name, qos)
        self._timer = None
        if self._all or any(t not in self._subs for t in wanted):
            # steady clock: discovery must run also while a sim clock stands still
            self._timer = self.create_timer(discovery_period, self._discover, clock=Clock(clock_type=ClockType.STEADY_TIME))
            self._discover()

    # -- subscriptions --------------------------------------------------------------------------
    def _subscribe(self, topic: str, type_name: str, offered_qos: QoSProfile, offered_list=None) -> None:
        type_name = normalize_type(type_name)
        cls = message_class(type_name)
        self.writer.add_topic(topic, type_name, qos=offered_list if offered_list else offered_qos)

        stats = self.stats.topic(topic)

        def callback(data, info, _topic=topic, _type=type_name, _stats=stats):
            self._on_message(_topic, _type, data, info, _stats)

        sub = self._subs[topic] = self.create_subscription(cls, topic, callback, _recording_qos(offered_qos, self.queue_depth),
                                                        raw=True)
        self._publisher_count[topic] = sub.get_publisher_count
        self.get_logger().debug(f"recording {topic} [{type_name}]")

    def _discover(self) -> None:
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or not types:
                continue
            if self._all:
                if topic in EXCLUDED_IN_ALL:
                    continue
            elif topic not in self._wanted:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            try:
                if topic in T.TOPIC_TYPES:
                    type_name, qos = T.TOPIC_TYPES[topic]
                    self._subscribe(topic, type_name, qos)
                else:
                    self._subscribe(topic, types[0], _adapt_to_publishers(infos, self.queue_depth),
                                    [i.qos_profile for i in infos])
            except Exception as exc:  # e.g. a type not installed here: skip it, keep recording
                self.get_logger().warning(f"cannot record {topic} [{types[0]}]: {exc}")
                self._subs[topic] = None

    def _on_message(self, topic: str, type_name: str, data: bytes, info, stats=None) -> None:
        if self._closed:
            return
        recv = int(info.get("received_timestamp") or 0) if isinstance(info, dict) else 0
        if self._use_sim:
            recv = self.get_clock().now().nanoseconds
        elif recv <= 0:
            recv = time.time_ns()
        sent = int(info.get("source_timestamp") or recv) if isinstance(info, dict) else recv
        seq = (info.get("publication_sequence_number") or 0) if isinstance(info, dict) else 0
        self.writer.write(topic, type_name, data, recv, sent, seq)
        if stats is not None:  # the publisher count is asked only when a number does not continue a stream
            stats.add(data, seq, self._publisher_count.get(topic))

    def take_pending(self, max_messages: int = 100000) -> int:
        """Write every message already queued on the subscriptions, taken directly (no executor round per
        message: several times faster, so a standalone recorder keeps up and its backlog, lost to a kill -9,
        stays small). Returns the number taken."""
        n = 0
        for sub in list(self._subs.values()):
            if sub is None:
                continue
            while n < max_messages and not self._closed:
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:  # destroyed meanwhile
                    break
                if got is None:
                    break
                sub.callback(*got)
                n += 1
        return n

    # -- queries / shutdown ---------------------------------------------------------------------
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return self.writer.counts()

    def loss_summary(self) -> dict[str, dict]:
        """Per topic: received, lost (estimate), sequence_lost, and on grid topics stamp_lost / duplicates /
        backwards / period_ns (see recorder_stats)."""
        return self.stats.summary()

    def ready(self) -> bool:
        """Every recorded topic that has publishers in the graph is matched by our subscription."""
        for topic, sub in self._subs.items():
            if sub is not None and self.count_publishers(topic) > 0 and sub.get_publisher_count() == 0:
                return False
        return True

    def matched_publishers(self) -> dict[str, int]:
        """Publishers our subscription has matched, per recorded topic (messages sent before a match are not
        received by a volatile subscription)."""
        return {t: s.get_publisher_count() for t, s in self._subs.items() if s is not None}

    @property
    def recorded_topics(self) -> list[str]:
        return [t for t, s in self._subs.items() if s is not None]

    def close(self) -> None:
        """Stop recording and finalize the bag (idempotent)."""
        if self._closed:
            return
        self._closed = True
        if self._timer is not None:
            self._timer.cancel()
        self.problems = self.stats.problems()
        self.writer.set_metadata(METADATA_NAME, self.stats.metadata(self.writer.counts()))
        self.writer.close()
        for line in self.problems:
            try:
                self.get_logger().warning(f"{self.path}: {line}")
            except Exception:  # logging already shut down: the caller still has self.problems
                print(f"[{self.get_name()}] WARNING {self.path}: {line}", file=sys.stderr, flush=True)

    def destroy_node(self):
        self.close()
        return super().destroy_node()


def drain(executor, rec: BagRecorder, quiet_s: float = 0.1, max_s: float = 60.0) -> None:
    """Take what is still queued: spin until no new message for `quiet_s` (at most `max_s`). A recorder that fell
    behind may have up to RECORD_DEPTH messages per topic queued (seconds of work): a short `max_s` would drop
    them silently at close."""
    deadline = time.monotonic() + max_s
    last_n, last_change = rec.writer.message_count, time.monotonic()
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
        n = rec.writer.message_count
        if n != last_n:
            last_n, last_change = n, time.monotonic()
        elif time.monotonic() - last_change >= quiet_s:
            return


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", "-o", default=None, help="output .mcap file (default: tsr_<time>.mcap)")
    parser.add_argument("--topics", nargs="+", default=None,
                        help="topics to record (default: all TSR topics of tsr_msgs_py.topics)")
    parser.add_argument("--all", "-a", action="store_true", help="record every discovered topic")
    parser.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd")
    parser.add_argument("--chunk-size", type=number(int, lo=1, what=" bytes"), default=DEFAULT_CHUNK_SIZE,
                        help="chunk size in bytes")
    parser.add_argument("--queue-depth", type=number(int, lo=1, hi=RECORD_DEPTH, what=" messages"),
                        default=STANDALONE_QUEUE_DEPTH,
                        help="messages per topic received but not yet written; a kill -9 loses at most these plus "
                             "the open chunk (1 s); a recorder stalled longer than this drops (and counts) the oldest")
    parser.add_argument("--node-name", default="tsr_bag_recorder")
    parser.add_argument("--use-sim-time", action="store_true", help="log times from /clock")


def run(args) -> int:
    """Record until SIGINT / SIGTERM, then finalize the file. Returns the exit code."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    prog = getattr(args, "prog", "tsr-bag record")
    out = args.out or time.strftime("tsr_%Y%m%d_%H%M%S.mcap")
    if args.all and args.topics:
        return fail(prog, "give either --topics or --all, not both")
    try:  # before any ROS work
        check_out_file(out)
    except UsageError as exc:
        return fail(prog, exc)
    topics = ALL if args.all else args.topics
    stop = []

    def on_signal(signum, _frame):
        stop.append(signum)

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    rec = None
    try:
        overrides = [Parameter("use_sim_time", value=True)] if args.use_sim_time else []
        try:
            rec = BagRecorder(args.node_name, out, topics, compression=args.compression,
                              chunk_size=args.chunk_size, parameter_overrides=overrides,
                              queue_depth=getattr(args, "queue_depth", STANDALONE_QUEUE_DEPTH))
        except Exception as exc:
            print(f"tsr-bag record: {exc}", file=sys.stderr)
            return 1
        print(f"recording to {rec.path} ({'all topics' if topics == ALL else ', '.join(rec._wanted)})", flush=True)
        executor = SingleThreadedExecutor()
        executor.add_node(rec)
        matched: set[str] = set()
        while not stop:
            executor.spin_once(timeout_sec=0.1)
            rec.take_pending()  # the backlog at once, not one message per spin
            rec.writer.flush_due()  # a quiet stream's last chunk goes to disk too (kill -9 bound)
            for topic, n in rec.matched_publishers().items():  # tell when a topic's publishers are matched
                if n and topic not in matched:
                    matched.add(topic)
                    print(f"matched {topic} ({n} publisher{'s' if n > 1 else ''})", flush=True)
        drain(executor, rec)
        rec.close()
        counts = rec.counts()
        print(f"stopped by {signal.Signals(stop[0]).name}: {sum(counts.values())} messages written to {rec.path}",
              flush=True)
        for topic, n in sorted(counts.items()):
            print(f"  {topic}: {n}", flush=True)
        lost = sum(s["lost"] for s in rec.loss_summary().values())
        print(f"lost (estimated from sequence numbers and stamps): {lost}", flush=True)
        for line in rec.problems:
            print(f"tsr-bag record: WARNING {line}", file=sys.stderr, flush=True)
        executor.remove_node(rec)
        return 0
    finally:
        if rec is not None:
            rec.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in old.items():
            signal.signal(s, h)


def main(argv=None) -> int:
    parser = OneLineParser(prog="recorder_node", description="Record TSR topics to a rosbag2-compatible MCAP file.")
    add_arguments(parser)
    args, _ros_args = parser.parse_known_args(argv)
    args.prog = parser.prog
    return run(args)


if __name__ == "__main__":
    sys.exit(main())
