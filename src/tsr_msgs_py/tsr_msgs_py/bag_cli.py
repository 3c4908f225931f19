"""`tsr-bag`: record, play, info and recover rosbag2-compatible MCAP bags (no rosbag2 needed).

    tsr-bag record --out run.mcap [--topics T ...] [--all]
    tsr-bag play run.mcap [--rate R] [--topics T ...] [--clock] [--wait-for-subscribers]
    tsr-bag info run.mcap [--json]
    tsr-bag recover run.mcap [--out fixed.mcap]
"""
from __future__ import annotations

import argparse
import os
import math
import json
import signal
import sys
import time
from pathlib import Path

from .bag import BagError, BagReader, format_info, info, qos_profiles, recover
from .cli_checks import OneLineParser, UsageError, check_bag, check_out_file, fail, number

CLOCK_TOPIC = "/clock"


def _qos_from_recorded(profiles: list[dict]):
    """Publisher QoS for replay from the recorded offered profiles (deep history, no losses)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    rel = ReliabilityPolicy.RELIABLE
    dur = DurabilityPolicy.VOLATILE
    depth = 1000
    if profiles:
        if all(str(p.get("reliability", "")).lower() == "best_effort" for p in profiles):
            rel = ReliabilityPolicy.BEST_EFFORT
        if all(str(p.get("durability", "")).lower() == "transient_local" for p in profiles):
            dur = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=rel, durability=dur)


def play(path, rate: float = 1.0, topics=None, clock: bool = False, clock_hz: float = 40.0,
         wait_for_subscribers: bool = False, wait_timeout: float = 10.0, node_name: str = "tsr_bag_player",
         stop=None, log=print, context=None) -> dict:
    """Republish the raw messages of a bag with their original timing / rate (rate 0: no waiting).

    Needs rclpy to be initialized. Returns per-topic counts of published messages.
    `stop`: optional callable returning True to abort.
    """
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    if not (math.isfinite(rate) and rate >= 0):
        raise BagError(f"play: rate must be a finite number >= 0 (0: as fast as possible), got {rate}")
    d = info(path)
    wanted = set(topics) if topics else None
    selected = [t for t in d["topics"] if wanted is None or t["topic"] in wanted]
    if wanted:
        missing = wanted - {t["topic"] for t in d["topics"]}
        if missing:
            raise BagError(f"play: topics not in {path}: {sorted(missing)}")
    if clock:  # our /clock replaces the recorded one
        selected = [t for t in selected if t["topic"] != CLOCK_TOPIC]
    if not selected:
        raise BagError(f"play: nothing to play in {path}")
    from .bag import message_class

    node = rclpy.create_node(node_name, context=context)
    pubs = {}
    try:
        for t in selected:
            qos = _qos_from_recorded(qos_profiles(t.get("offered_qos_profiles", "")))
            from . import topics as _topics
            from rclpy.qos import DurabilityPolicy
            known = _topics.TOPIC_TYPES.get(t["topic"])
            if known is not None and known[1].durability == DurabilityPolicy.TRANSIENT_LOCAL:
                # today's readers of a TSR topic (e.g. the controller's transient-local state subscription)
                # match only a transient-local writer; older bags recorded these streams volatile
                qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
            pubs[t["topic"]] = node.create_publisher(message_class(t["type"]), t["topic"], qos)
        clock_pub = None
        if clock:
            from rosgraph_msgs.msg import Clock

            clock_pub = node.create_publisher(Clock, CLOCK_TOPIC, QoSProfile(
                history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE))
        if wait_for_subscribers:
            deadline = time.monotonic() + wait_timeout
            waited = dict(pubs, **({CLOCK_TOPIC: clock_pub} if clock_pub is not None else {}))
            while time.monotonic() < deadline and not all(p.get_subscription_count() > 0 for p in waited.values()):
                time.sleep(0.01)
            lacking = [t for t, p in waited.items() if p.get_subscription_count() == 0]
            if lacking:
                log(f"tsr-bag play: no subscriber after {wait_timeout} s on {lacking}; playing anyway")

        def publish_clock(bag_ns: int):
            from rosgraph_msgs.msg import Clock

            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = bag_ns // 1_000_000_000, bag_ns % 1_000_000_000
            clock_pub.publish(msg)

        counts = {t: 0 for t in pubs}
        t0_bag = None
        t0_wall = time.monotonic()
        last_clock = -1.0
        period = 1.0 / clock_hz if clock_hz > 0 else 0.0
        reader = BagReader(path)
        for m in reader.messages(pubs.keys()):
            if stop is not None and stop():
                break
            if t0_bag is None:
                t0_bag = m.log_time_ns
                t0_wall = time.monotonic()
            if rate > 0:
                target = t0_wall + (m.log_time_ns - t0_bag) * 1e-9 / rate
                while True:
                    now = time.monotonic()
                    if clock_pub is not None and now - last_clock >= period:
                        bag_now = t0_bag + int(min(now - t0_wall, target - t0_wall) * rate * 1e9)
                        publish_clock(bag_now)
                        last_clock = now
                    if now >= target or (stop is not None and stop()):
                        break
                    time.sleep(min(target - now, period if clock_pub is not None else 0.05))
            elif clock_pub is not None:
                publish_clock(m.log_time_ns)
            pubs[m.topic].publish(m.data)
            counts[m.topic] += 1
        if reader.truncated:
            log(f"tsr-bag play: {path} is truncated ({reader.error}); played the readable messages")
        for p in pubs.values():  # let reliable subscribers get everything before we go
            p.wait_for_all_acked(Duration(seconds=5))
        return counts
    finally:
        node.destroy_node()


def _cmd_record(args) -> int:
    from .recorder_node import run

    return run(args)


def _check_play(args) -> None:
    check_bag(args.bag)
    if args.topics:
        have = {t["topic"] for t in info(args.bag)["topics"]}
        missing = sorted(set(args.topics) - have)
        if missing:
            raise UsageError(f"--topics: not in {args.bag}: {', '.join(missing)}")


def _cmd_play(args) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    _check_play(args)
    stop = []
    old = {s: signal.signal(s, lambda n, f: stop.append(n)) for s in (signal.SIGINT, signal.SIGTERM)}
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    try:
        counts = play(args.bag, rate=args.rate, topics=args.topics, clock=args.clock, clock_hz=args.clock_hz,
                      wait_for_subscribers=args.wait_for_subscribers, wait_timeout=args.wait_timeout,
                      stop=lambda: bool(stop), log=lambda s: print(s, file=sys.stderr))
        print(f"played {sum(counts.values())} messages" + (" (interrupted)" if stop else ""), flush=True)
        for t, n in sorted(counts.items()):
            print(f"  {t}: {n}", flush=True)
        return 130 if stop else 0
    finally:
        if rclpy.ok():
            rclpy.shutdown()
        for s, h in old.items():
            signal.signal(s, h)


def _cmd_info(args) -> int:
    d = info(check_bag(args.bag))
    print(json.dumps(d, indent=2, allow_nan=False) if args.json else format_info(d))
    return 0


def _cmd_recover(args) -> int:
    src = check_bag(args.bag)
    out = check_out_file(Path(args.out) if args.out else src.with_name(src.stem + ".recovered.mcap"))
    if out.resolve() == src.resolve():
        raise UsageError(f"--out {out}: must differ from the bag it recovers")
    r = recover(src, out)
    state = f"source truncated ({r['source_error']})" if r["source_truncated"] else "source was complete"
    print(f"recovered {r['message_count']} messages into {out}; {state}")
    for t, n in sorted(r["counts"].items()):
        print(f"  {t}: {n}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from .recorder_node import add_arguments

    p = OneLineParser(prog="tsr-bag", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    rec = sub.add_parser("record", help="record topics to an MCAP file (SIGINT / SIGTERM finalize it)")
    add_arguments(rec)
    rec.set_defaults(func=_cmd_record)
    pl = sub.add_parser("play", help="republish a bag's messages with their original timing")
    pl.add_argument("bag")
    pl.add_argument("--rate", "-r", type=number(float, lo=0.0), default=1.0, help="time scale (0: as fast as possible)")
    pl.add_argument("--topics", nargs="+", default=None, help="only these topics")
    pl.add_argument("--clock", action="store_true", help="publish /clock from the bag time")
    pl.add_argument("--clock-hz", type=number(float, lo=0.0, lo_open=True, what=" Hz"), default=40.0,
                    help="/clock rate while waiting [Hz]")
    pl.add_argument("--wait-for-subscribers", action="store_true",
                    help="wait (up to --wait-timeout s) until every played topic has a subscriber")
    pl.add_argument("--wait-timeout", type=number(float, lo=0.0, what=" s"), default=10.0)
    pl.set_defaults(func=_cmd_play)
    inf = sub.add_parser("info", help="topics, types, counts, duration (works on unfinished files)")
    inf.add_argument("bag")
    inf.add_argument("--json", action="store_true")
    inf.set_defaults(func=_cmd_info)
    rc = sub.add_parser("recover", help="rewrite the readable messages of a truncated bag into a finished one")
    rc.add_argument("bag")
    rc.add_argument("--out", "-o", default=None, help="output (default: BAG.recovered.mcap)")
    rc.set_defaults(func=_cmd_recover)
    return p


def main(argv=None) -> int:
    """Exit codes: 0 done, 2 bad input (one stderr line naming it, checked before any work), 1 failure while
    working, 130 interrupted (play)."""
    args, _ros_args = build_parser().parse_known_args(argv)
    prog = f"tsr-bag {args.cmd}"
    try:
        return args.func(args)
    except UsageError as exc:
        return fail(prog, exc)
    except (BagError, OSError) as exc:
        print(f"{prog}: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
