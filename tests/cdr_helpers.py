"""Test helper: CDR bytes of a message exactly as a raw subscriber receives them (moved from tsr_msgs_py.bag)."""
import os
import sys
import threading


def serialize(msg) -> bytes:
    """CDR bytes of `msg` as a raw subscriber receives them.

    rclpy.serialization.serialize_message returns the rmw's buffer estimate, which for empty
    float64 sequences is longer than the message (trailing padding the wire payload does not
    have; strict readers such as rosbags reject it). Cut it to the shortest prefix that still
    deserializes (binary search: deserializability is monotone in the prefix length).
    """
    from rclpy.serialization import deserialize_message, serialize_message

    data = serialize_message(msg)
    cls = type(msg)

    def ok(n: int) -> bool:
        try:
            deserialize_message(data[:n], cls)
            return True
        except Exception:
            return False

    lo, hi = 4, len(data)  # ok(hi) holds
    if not ok(hi - 1):
        return data
    with _quiet_stderr():  # failed tries print "sequence size exceeds remaining buffer"
        while lo < hi:
            mid = (lo + hi) // 2
            if ok(mid):
                hi = mid
            else:
                lo = mid + 1
    return data[:hi]


_STDERR_LOCK = threading.Lock()


class _quiet_stderr:
    """Silence C-level writes to fd 2 for a moment."""

    def __enter__(self):
        _STDERR_LOCK.acquire()
        try:
            sys.stderr.flush()
            self._saved = os.dup(2)
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, 2)
            os.close(devnull)
        except OSError:
            self._saved = None
        return self

    def __exit__(self, *exc):
        if self._saved is not None:
            os.dup2(self._saved, 2)
            os.close(self._saved)
        _STDERR_LOCK.release()
        return False
