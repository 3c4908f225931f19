"""A run stopped by SIGINT or SIGTERM leaves a finalized, readable bag."""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tsr_msgs_py import topics
from tsr_msgs_py.bag import BagReader, decode, info
from tsr_msgs_py.views import Trajectory

BAG = Path(__file__).resolve().parents[1] / "bags" / "chapter_closed_loop.mcap"


@pytest.fixture
def saved_plan(reference_plan):
    return reference_plan


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_finalizes_the_bag(tmp_path, saved_plan, sig):
    bag = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tsr_sil.sil", "--plan", str(saved_plan), "--bag", str(bag),
                             "--rate", "20"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    line = ""
    flown = 0.0
    while flown < 1.0 and time.monotonic() < deadline:  # progress: the loop has flown at least 1 s
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
        if "t =" in line:
            flown = float(line.split("t =")[1].split("/")[0])
    proc.send_signal(sig)
    out = proc.communicate(timeout=60)[0]
    assert proc.returncode == 130, out
    summary = info(bag)
    assert summary["has_summary"] and summary["finished"] and not summary["truncated"]
    counts = {t["topic"]: t["count"] for t in summary["topics"]}
    assert counts[topics.STATE] > 10 and counts[topics.COMMAND] > 10
    assert os.path.getsize(bag) > 0


def test_sigkill_with_default_settings_leaves_the_completed_chunks_readable(tmp_path, saved_plan):
    from tsr_msgs_py.bag import recover

    bag = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tsr_sil.sil", "--plan", str(saved_plan), "--bag", str(bag),
                             "--rate", "20"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    seen = 0
    while seen < 2 and time.monotonic() < deadline:  # two progress lines: > 2 s of recording
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
        seen += "t =" in line
    proc.kill()
    proc.wait(timeout=30)
    assert not info(bag)["has_summary"]
    fixed = tmp_path / "fixed.mcap"
    recover(bag, fixed)
    counts = {t["topic"]: t["count"] for t in info(fixed)["topics"]}
    assert counts.get(topics.STATE, 0) > 100


@pytest.mark.parametrize("processes", [False, True], ids=["in-process", "processes"])
def test_sigint_stops_the_flight_at_once_and_finishes_the_bag(tmp_path, saved_plan, processes):
    # the bag drain used to spin the executor still hosting plant and controller: the flight went on to t_f
    # (50-60 s after the Ctrl-C); now the flight stops first and the drain takes only what is queued
    bag = tmp_path / "run.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "tsr_sil.sil", "--plan", str(saved_plan), "--bag", str(bag),
                             "--rate", "50", *(["--processes"] * processes)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 120
    line = ""
    while "t =" not in line and time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line and proc.poll() is not None:
            break
    proc.send_signal(signal.SIGINT)
    t0 = time.monotonic()
    out = proc.communicate(timeout=120)[0]
    print(f"stopped {time.monotonic() - t0:.2f} s after SIGINT")  # speed is reported, not asserted
    assert proc.returncode == 130, out
    summary = info(bag)
    assert summary["has_summary"] and summary["finished"] and not summary["truncated"]
    t_signal = float(line.split("t =")[1].split("/")[0])  # simulated time shown when the signal was sent
    last_t = max(decode(m).header.stamp.sec for m in BagReader(bag).messages([topics.STATE]))
    # the flight stops at the signal (the margin covers this test's own reading latency), not at t_f = 230 s
    assert last_t <= t_signal + 60.0, (t_signal, last_t)
