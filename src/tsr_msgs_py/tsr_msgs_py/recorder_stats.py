"""Loss detection for the recorder, pure Python (no ROS): what arrived per topic, and what did not.

Two independent signals, per topic:
- publication sequence numbers (every DDS writer numbers its samples 1, 2, 3, ...): a jump is a loss.
  Several publishers on one topic interleave their numbers; `SequenceGaps` follows one stream per
  publisher (the caller says how many publishers the topic has), so interleaving is not a loss. The first
  number seen of a stream is never a loss (late joiners start anywhere).
- stamps of grid topics (the lockstep streams are stamped t_k = k * period, `grid_gaps`): a step of n
  periods means n - 1 missing messages; a repeated stamp is a duplicate, a smaller one goes backwards.
  The period is inferred from the stamps (the smallest step, when most steps are that step).
`lost` of a topic is the larger of the two estimates. (The rmw's "message lost" event is not raised by
rmw_fastrtps_cpp here in any of the loss cases measured, so it is not used.)
"""
from __future__ import annotations

import json
import struct
from array import array
from typing import Callable, Iterable, Mapping

FORMAT = "tsr_recorder/1"
METADATA_NAME = "tsr_recorder"  # MCAP metadata record written by the recorder at close


def cdr_stamp_ns(data: bytes) -> int | None:
    """Stamp [ns] of a CDR message whose first field is a builtin_interfaces/Time (std_msgs/Header.stamp,
    rosgraph_msgs/Clock.clock), read from the raw bytes; None if it cannot be one."""
    if len(data) < 12:
        return None
    little = bool(data[1] & 1)  # encapsulation 0x0000 CDR_BE, 0x0001 CDR_LE
    sec, nsec = struct.unpack_from("<iI" if little else ">iI", data, 4)
    if nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


def grid_gaps(stamps_ns: Iterable[int], period_ns: int | None = None) -> dict:
    """Missing, duplicate and backwards stamps of a stream stamped on a grid t_k = k * period.

    duplicates / backwards: steps in arrival order that repeat / go below the previous stamp. lost: grid points
    between the smallest and the largest stamp that never arrived. period_ns: the grid step; None infers it as
    the typical smallest step between distinct stamps (the median of the steps within 1.5x of the smallest), and
    gives lost = None when fewer than half of the steps are that step (not a grid: no estimate rather than a
    wrong one).
    """
    s = list(stamps_ns)
    diffs = [b - a for a, b in zip(s, s[1:])]
    out = {"stamps": len(s), "duplicates": sum(1 for d in diffs if d == 0),
           "backwards": sum(1 for d in diffs if d < 0), "period_ns": period_ns, "lost": 0 if len(s) < 2 else None}
    u = sorted(set(s))
    steps = [b - a for a, b in zip(u, u[1:])]
    if not steps:
        out["lost"] = 0
        return out
    if period_ns is None:
        low = sorted(steps)
        cluster = [d for d in low if d <= 1.5 * low[0]]
        if 2 * len(cluster) < len(steps):
            return out
        period_ns = cluster[len(cluster) // 2]
    out["period_ns"] = int(period_ns)
    out["lost"] = int(sum(round(d / period_ns) - 1 for d in steps if d > 1.5 * period_ns))
    return out


class SequenceGaps:
    """Missing publication sequence numbers of one topic, with one stream per publisher."""

    def __init__(self):
        self.streams: list[list[int]] = []  # [last sequence number, last update tick] per publisher stream
        self.lost = 0
        self.restarts = 0  # a stream replaced by a writer that started again at a lower number
        self.unseen_before_first = 0  # numbers below the first one seen of each stream: sent before we matched, or lost
        self._tick = 0

    def feed(self, seq: int, publishers: int | Callable[[], int] | None = None) -> int:
        """Account one message; returns how many messages it shows as lost (0 normally).

        publishers: how many publishers the topic has now (or a callable asked only when `seq` does not continue a
        stream); None: assume as many as streams seen.
        Loss before the first message seen of a publisher cannot be told from messages sent before the subscription
        matched: it is counted apart, in `unseen_before_first`, not in `lost`.
        """
        seq = int(seq)
        if seq <= 0:  # the rmw does not number samples
            return 0
        self._tick += 1
        for st in self.streams:
            if st[0] == seq - 1:
                st[0], st[1] = seq, self._tick
                return 0
        n_pub = publishers() if callable(publishers) else publishers
        if n_pub is not None:
            n_pub = max(1, int(n_pub))
            while len(self.streams) > n_pub:  # a publisher left: forget its least recently updated stream
                self.streams.remove(min(self.streams, key=lambda st: st[1]))
        if not self.streams or (n_pub is not None and len(self.streams) < n_pub):
            self.streams.append([seq, self._tick])  # first message of a publisher: it may start anywhere
            self.unseen_before_first += seq - 1
            return 0
        below = [st for st in self.streams if st[0] < seq]
        if seq == 1 or not below:  # a new writer replaced one that left (restart)
            self.restarts += 1
            st = min(self.streams, key=lambda st: st[1])
            st[0], st[1] = seq, self._tick
            return 0
        st = max(below, key=lambda st: st[0])
        gap = seq - st[0] - 1
        self.lost += gap
        st[0], st[1] = seq, self._tick
        return gap


class TopicStats:
    """Received count and loss signals of one recorded topic."""

    def __init__(self, topic: str, grid: bool = False):
        self.topic = topic
        self.grid = grid
        self.received = 0
        self.seq = SequenceGaps()
        self.stamps = array("q")

    def add(self, data: bytes, seq: int = 0, publishers: int | Callable[[], int] | None = None) -> int:
        """Account one received message; returns the sequence gap it shows (0 normally)."""
        self.received += 1
        if self.grid:
            stamp = cdr_stamp_ns(data)
            if stamp is not None:
                self.stamps.append(stamp)
        return self.seq.feed(seq, publishers)

    def summary(self) -> dict:
        out = {"received": self.received, "lost": 0, "sequence_lost": self.seq.lost,
               "publisher_restarts": self.seq.restarts, "unseen_before_first": self.seq.unseen_before_first}
        if self.grid:
            g = grid_gaps(self.stamps)
            out.update(stamp_lost=g["lost"], duplicates=g["duplicates"], backwards=g["backwards"],
                       period_ns=g["period_ns"])
        out["lost"] = max(self.seq.lost, out.get("stamp_lost") or 0)
        return out


class RecorderStats:
    """Per-topic TopicStats and the "tsr_recorder" metadata record built from them."""

    def __init__(self, grid_topics: Iterable[str] = ()):
        self.grid_topics = set(grid_topics)
        self.topics: dict[str, TopicStats] = {}

    def topic(self, name: str) -> TopicStats:
        t = self.topics.get(name)
        if t is None:
            t = self.topics[name] = TopicStats(name, grid=name in self.grid_topics)
        return t

    def summary(self) -> dict[str, dict]:
        return {name: t.summary() for name, t in sorted(self.topics.items())}

    def metadata(self, written: Mapping[str, int] | None = None) -> dict[str, str]:
        """The MCAP metadata record (string map): format, total received / lost, and per-topic JSON."""
        per = self.summary()
        for name, n in (written or {}).items():
            per.setdefault(name, TopicStats(name).summary())["written"] = int(n)
        return {"format": FORMAT, "received_total": str(sum(t["received"] for t in per.values())),
                "lost_total": str(sum(t["lost"] for t in per.values())),
                "duplicates_total": str(sum(t.get("duplicates", 0) for t in per.values())),
                "backwards_total": str(sum(t.get("backwards", 0) for t in per.values())),
                "topics": json.dumps(per, sort_keys=True)}

    def problems(self) -> list[str]:
        """One line per topic with lost, duplicate or backwards messages (empty when the recording is clean)."""
        lines = []
        for name, s in self.summary().items():
            parts = []
            if s["lost"]:
                parts.append(f"{s['lost']} lost (sequence gaps {s['sequence_lost']}, stamp gaps "
                             f"{s.get('stamp_lost', '-')})")
            if s.get("duplicates"):
                parts.append(f"{s['duplicates']} duplicate stamps")
            if s.get("backwards"):
                parts.append(f"{s['backwards']} stamps going backwards")
            if self.topics[name].grid and s["unseen_before_first"]:
                parts.append(f"the first {s['unseen_before_first']} messages never seen (sent before the recorder "
                             "matched the publisher, or lost)")
            if parts:
                lines.append(f"{name}: {s['received']} received, " + ", ".join(parts))
        return lines


def parse_metadata(record: Mapping[str, str]) -> dict | None:
    """The "tsr_recorder" record as {'lost_total': int, ..., 'topics': {topic: {...}}}, or None if absent/invalid."""
    if not record or record.get("format") != FORMAT:
        return None
    try:
        return {"format": FORMAT, **{k: int(record[k]) for k in ("received_total", "lost_total", "duplicates_total",
                                                                    "backwards_total")},
                "topics": json.loads(record["topics"])}
    except (KeyError, ValueError):
        return None


__all__ = ["cdr_stamp_ns", "grid_gaps", "SequenceGaps", "TopicStats", "RecorderStats", "parse_metadata",
           "METADATA_NAME", "FORMAT"]
