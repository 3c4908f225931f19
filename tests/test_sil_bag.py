"""A recorded in-process SIL run: log times never go backwards in file order, and the recorder saw no loss."""
import json
from pathlib import Path

import pytest

from tsr_sil import sil
from tsr_msgs_py import bag, report
from tsr_msgs_py import topics as T
from tsr_msgs_py.views import Trajectory

SAVED = Path(__file__).resolve().parents[1] / "bags" / "chapter_closed_loop.mcap"


@pytest.fixture(scope="module")
def sil_bag(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("silbag")
    msg = next(bag.decode(m) for m in bag.BagReader(SAVED).messages([T.TRAJECTORY]))
    plan = tmp / "plan.npz"
    Trajectory.from_msg(msg).save(plan)
    path = tmp / "run.mcap"
    summary = sil.run(sil.build_parser().parse_args(["--json", "--deviation", "--plan", str(plan), "--bag", str(path)]))
    return path, summary


def test_log_times_are_non_decreasing_in_file_order(sil_bag):
    path, _ = sil_bag
    times = [(m.topic, m.log_time_ns) for m in bag.read_messages(path)]
    assert len(times) > 1000
    back = [(a, b) for a, b in zip(times, times[1:]) if b[1] < a[1]]
    assert back == [], f"{len(back)} log times go backwards, first {back[:3]}"
    topics_seen = {t for t, _ in times}
    assert {T.STATE, T.COMMAND, T.APPLIED_COMMAND, T.CLOCK} <= topics_seen
    meta = bag.info(path)
    assert meta["start_ns"] == times[0][1] and meta["end_ns"] == times[-1][1]


def test_recorder_reports_a_clean_lockstep_recording(sil_bag):
    path, summary = sil_bag
    rec = bag.info(path)["recorder"]
    assert rec is not None, "the bag has no tsr_recorder metadata record"
    assert rec["lost_total"] == 0 and rec["duplicates_total"] == 0 and rec["backwards_total"] == 0, rec
    state = rec["topics"][T.STATE]
    assert state["received"] == state["written"] == summary["steps"] + 1
    assert state["period_ns"] == 100_000_000 and state["stamp_lost"] == 0
    for topic in T.GRID_TOPICS:
        assert rec["topics"][topic]["stamp_lost"] == 0, topic


def test_report_of_the_sil_bag_is_strict_json(sil_bag, tmp_path):
    path, summary = sil_bag
    s, _ = report.report(path)
    assert s["final_error_C_m"] == pytest.approx(summary["final_error_C_m"], rel=1e-9)
    json.loads(report.to_json(s))  # no NaN / Infinity anywhere
