"""Loss detection of the recorder: the pure core (recorder_stats; no node, the CDR inputs come from rclpy serialization)."""
import json

import numpy as np

from tsr_msgs_py import views
from tsr_msgs_py.recorder_stats import (METADATA_NAME, RecorderStats, SequenceGaps, cdr_stamp_ns, grid_gaps,
                                        parse_metadata)
from cdr_helpers import serialize

P = 100_000_000  # 0.1 s grid


def test_grid_gaps_counts_missing_duplicate_and_backward_stamps():
    stamps = [k * P for k in range(10)]
    assert grid_gaps(stamps) == {"stamps": 10, "duplicates": 0, "backwards": 0, "period_ns": P, "lost": 0}
    holes = [s for k, s in enumerate(stamps) if k not in (3, 6, 7)]
    assert grid_gaps(holes)["lost"] == 3
    g = grid_gaps([0, P, P, 2 * P, P, 3 * P])
    assert (g["duplicates"], g["backwards"], g["lost"]) == (1, 1, 0)
    assert grid_gaps([0, 1, 5, 6, 100, 1000])["lost"] is None  # not a grid: no estimate rather than a wrong one
    assert grid_gaps([0, 10 * P], period_ns=P)["lost"] == 9
    assert grid_gaps([7])["lost"] == 0


def test_sequence_gaps_one_and_several_publishers():
    s = SequenceGaps()
    assert [s.feed(q, 1) for q in (5, 6, 7, 10, 11)] == [0, 0, 0, 2, 0]  # first number seen: a late join, no loss
    assert s.lost == 2
    two = SequenceGaps()  # two publishers interleaved (plant and controller on /diagnostics)
    for q in (1, 1, 2, 2, 3, 3, 4, 4):
        two.feed(q, 2)
    assert two.lost == 0
    for q in (5, 8, 9, 5, 6):  # one publisher lost 6, 7; then the other one sends 5 and 6
        two.feed(q, 2)
    assert two.lost == 2
    r = SequenceGaps()
    for q in (1, 2, 3, 1, 2):  # the publisher was restarted: a new writer numbers from 1 again
        r.feed(q, 1)
    assert (r.lost, r.restarts) == (0, 1)
    assert SequenceGaps().feed(0, 1) == 0  # rmw without sequence numbers


def test_cdr_stamp_of_header_and_clock_messages():
    from rosgraph_msgs.msg import Clock

    assert cdr_stamp_ns(serialize(views.State(12.3, np.zeros(6)).to_msg())) == 12_300_000_000
    c = Clock()
    c.clock = views.seconds_to_stamp(4.5)
    assert cdr_stamp_ns(serialize(c)) == 4_500_000_000
    assert cdr_stamp_ns(b"\x00\x01\x00\x00") is None


def test_recorder_stats_metadata_round_trip_and_problems():
    st = RecorderStats(["/s"])
    for k in (0, 1, 2, 5, 6):  # 3, 4 missing
        st.topic("/s").add(serialize(views.State(k * 0.1, np.zeros(6)).to_msg()), seq=k + 1, publishers=1)
    st.topic("/other").add(b"\x00\x01\x00\x00", seq=1, publishers=1)
    meta = st.metadata({"/s": 5, "/other": 1})
    assert all(isinstance(v, str) for v in meta.values())
    back = parse_metadata(meta)
    assert back["lost_total"] == 2 and back["received_total"] == 6
    assert back["topics"]["/s"] == {**back["topics"]["/s"], "received": 5, "lost": 2, "sequence_lost": 2,
                                    "stamp_lost": 2, "written": 5}
    assert st.problems() == ["/s: 5 received, 2 lost (sequence gaps 2, stamp gaps 2)"]
    assert json.loads(meta["topics"])["/other"]["lost"] == 0
    assert parse_metadata({}) is None and METADATA_NAME == "tsr_recorder"
