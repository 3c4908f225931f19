"""`info` (like `ros2 bag info`, also for unfinished files) and `recover` (rewrite a truncated bag)."""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

from .bag_reader import BagReader
from .bag_schema import DEFAULT_CHUNK_SIZE, BagError
from .bag_writer import BagWriter
from .recorder_stats import METADATA_NAME, parse_metadata


def _summary(path: Path):
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None, None, {}
            header = reader.get_header()
            meta = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
            return summary, header, meta
    except Exception:  # no footer / summary: caller scans
        return None, None, {}


def info(path) -> dict:
    """Topics, types, counts, start/end/duration of a bag; scans chunks if it has no summary."""
    path = Path(path)
    reader = BagReader(path)  # checks existence and magic
    summary, header, meta = _summary(path)
    topics: dict[str, dict] = {}
    if summary is not None:
        st = summary.statistics
        for cid, ch in sorted(summary.channels.items()):
            schema = summary.schemas.get(ch.schema_id)
            topics[ch.topic] = {"topic": ch.topic, "type": schema.name if schema else "",
                                "count": int(st.channel_message_counts.get(cid, 0)),
                                "offered_qos_profiles": ch.metadata.get("offered_qos_profiles", ""),
                                "topic_type_hash": ch.metadata.get("topic_type_hash", "")}
        count = int(st.message_count)
        start = int(st.message_start_time) if count else None
        end = int(st.message_end_time) if count else None
        finished, truncated, error, chunks = True, False, "", int(st.chunk_count)
    else:
        start = end = None
        count = 0
        for m in reader.messages():
            count += 1
            start = m.log_time_ns if start is None else min(start, m.log_time_ns)
            end = m.log_time_ns if end is None else max(end, m.log_time_ns)
            t = topics.get(m.topic)
            if t is None:
                t = topics[m.topic] = {"topic": m.topic, "type": m.type, "count": 0}
            t["count"] += 1
        for ch in reader.channels.values():  # channels declared but without messages
            if ch.topic not in topics:
                topics[ch.topic] = {"topic": ch.topic, "type": reader.type_of(ch), "count": 0}
        for t in topics.values():
            ch = next((c for c in reader.channels.values() if c.topic == t["topic"]), None)
            t["offered_qos_profiles"] = ch.metadata.get("offered_qos_profiles", "") if ch else ""
            t["topic_type_hash"] = ch.metadata.get("topic_type_hash", "") if ch else ""
        header, meta = reader.header, reader.metadata
        finished, truncated, error, chunks = reader.finished, reader.truncated, reader.error, None
    return {
        "path": str(path),
        "size_bytes": path.stat().st_size,
        "profile": header.profile if header else "",
        "library": header.library if header else "",
        "has_summary": summary is not None,
        "finished": finished,
        "truncated": truncated,
        "error": error,
        "chunk_count": chunks,
        "has_rosbag2_metadata": "serialized_metadata" in meta.get("rosbag2", {}),
        "recorder": parse_metadata(meta.get(METADATA_NAME, {})),  # the recorder's received / lost counts, or None
        "message_count": count,
        "start_ns": start,
        "end_ns": end,
        "duration_s": (end - start) * 1e-9 if start is not None else 0.0,
        "topics": sorted(topics.values(), key=lambda t: t["topic"]),
    }


def format_info(d: Mapping) -> str:
    """Human-readable `info` (like `ros2 bag info`)."""
    lines = [
        f"Files:             {d['path']}",
        f"Bag size:          {d['size_bytes'] / 1024:.1f} KiB",
        "Storage id:        mcap (profile " + repr(d["profile"]) + ")",
        f"Duration:          {d['duration_s']:.3f} s",
    ]
    if d["start_ns"] is not None:
        lines.append(f"Start / end:       {d['start_ns'] * 1e-9:.6f} s / {d['end_ns'] * 1e-9:.6f} s")
    state = "finished (summary present)" if d["has_summary"] else (
        "NOT finished (no summary, messages counted by scanning)" + (f"; truncated: {d['error']}" if d["truncated"] else ""))
    lines.append(f"State:             {state}")
    lines.append(f"Messages:          {d['message_count']}")
    rec = d.get("recorder")
    if rec is not None:
        lost = [f"{t} {s['lost']}" for t, s in sorted(rec["topics"].items()) if s.get("lost")]
        lines.append(f"Recorder:          {rec['received_total']} received, {rec['lost_total']} lost (estimated)"
                     + (": " + ", ".join(lost) if lost else "")
                     + (f", {rec['duplicates_total']} duplicate stamps" if rec["duplicates_total"] else "")
                     + (f", {rec['backwards_total']} stamps going backwards" if rec["backwards_total"] else ""))
    width = max((len(t["topic"]) for t in d["topics"]), default=0)
    for i, t in enumerate(d["topics"]):
        head = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{head}{t['topic']:<{width}}  {t['type']:<40} count: {t['count']}")
    return "\n".join(lines)


def recover(src, dst, compression: str = "zstd", chunk_size: int = DEFAULT_CHUNK_SIZE) -> dict:
    """Rewrite the readable messages of a (possibly truncated) bag into a finished bag at `dst`.

    Keeps schemas, channel QoS and type hashes, and message times. Returns counts and whether the
    source was truncated.
    """
    src, dst = Path(src), Path(dst)
    if src.resolve() == dst.resolve():
        raise BagError(f"recover: destination {dst} must differ from the source")
    reader = BagReader(src)
    writer = BagWriter(dst, compression=compression, chunk_size=chunk_size, custom_data={"recovered_from": src.name})
    declared: set[int] = set()

    def declare_new_channels():
        for cid, ch in reader.channels.items():
            if cid not in declared:
                declared.add(cid)
                schema = reader.schemas.get(ch.schema_id)
                if schema is None:
                    continue
                writer.add_topic(ch.topic, schema.name, qos=ch.metadata.get("offered_qos_profiles", ""),
                                 topic_type_hash=ch.metadata.get("topic_type_hash", ""),
                                 schema_text=schema.data.decode())

    try:
        for m in reader.messages():
            declare_new_channels()
            writer.write(m.topic, None, m.data, m.log_time_ns, m.publish_time_ns, m.sequence)
        declare_new_channels()
        for name, values in reader.metadata.items():  # e.g. the recorder's counts, when the source was finished
            if name != "rosbag2":
                writer.set_metadata(name, values)
    finally:
        writer.close()
    return {"source": str(src), "output": str(dst), "message_count": writer.message_count,
            "counts": writer.counts(), "source_truncated": reader.truncated, "source_error": reader.error}


__all__ = ["info", "format_info", "recover"]
