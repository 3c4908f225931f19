"""Bad inputs to the installed console scripts (tsr-bag, recorder_node, tsr-report): exit 2, one stderr line
naming the input, no traceback, nothing done."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tsr_msgs_py import bag, views
from tsr_msgs_py import topics as T
from cdr_helpers import serialize

BIN = Path(sys.executable).parent
JS = "sensor_msgs/msg/JointState"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli")
    good = d / "good.mcap"
    with bag.BagWriter(good) as w:
        for k in range(3):
            w.write(T.STATE, JS, serialize(views.State(0.1 * k, np.zeros(6)).to_msg()), 1000 + k)
    nostates = d / "nostates.mcap"
    with bag.BagWriter(nostates) as w:
        w.add_topic(T.COMMAND, JS, T.COMMAND_QOS)
    corrupt = d / "corrupt.mcap"
    corrupt.write_bytes(b"PK\x03\x04 this is no bag")
    afile = d / "afile"
    afile.write_text("x")
    return {"good": good, "nostates": nostates, "corrupt": corrupt, "missing": d / "missing.mcap", "afile": afile,
            "dir": d, "under_file": afile / "out.mcap", "under_file_dir": afile / "rep", "proc": "/proc/tsr_cli_test"}


CASES = [  # (script, args with {placeholders}, text that must name the input)
    ("tsr-bag", ["info", "{missing}"], "missing.mcap"),
    ("tsr-bag", ["info", "{corrupt}"], "corrupt.mcap"),
    ("tsr-bag", ["info", "{dir}"], "not a file"),
    ("tsr-bag", ["recover", "{corrupt}"], "corrupt.mcap"),
    ("tsr-bag", ["recover", "{good}", "--out", "{under_file}"], "--out"),
    ("tsr-bag", ["recover", "{good}", "--out", "{proc}/x.mcap"], "--out"),
    ("tsr-bag", ["recover", "{good}", "--out", "{good}"], "--out"),
    ("tsr-bag", ["recover", "{good}", "--out", "{dir}"], "is a directory"),
    ("tsr-bag", ["record", "--out", "{under_file}", "--topics", "/x"], "--out"),
    ("tsr-bag", ["record", "--out", "{proc}/x.mcap"], "--out"),
    ("tsr-bag", ["record", "--out", "{dir}/r.mcap", "--chunk-size", "0"], "--chunk-size"),
    ("tsr-bag", ["record", "--out", "{dir}/r.mcap", "--chunk-size", "1e3"], "--chunk-size"),
    ("tsr-bag", ["record", "--out", "{dir}/r.mcap", "--topics", "/a", "--all"], "--all"),
    ("tsr-bag", ["play", "{missing}"], "missing.mcap"),
    ("tsr-bag", ["play", "{corrupt}"], "corrupt.mcap"),
    ("tsr-bag", ["play", "{good}", "--rate", "-1"], "--rate"),
    ("tsr-bag", ["play", "{good}", "--rate", "nan"], "--rate"),
    ("tsr-bag", ["play", "{good}", "--rate", "fast"], "--rate"),
    ("tsr-bag", ["play", "{good}", "--clock-hz", "0"], "--clock-hz"),
    ("tsr-bag", ["play", "{good}", "--wait-timeout", "-5"], "--wait-timeout"),
    ("tsr-bag", ["play", "{good}", "--topics", "/nope"], "/nope"),
    ("tsr-bag", [], "required"),
    ("tsr-bag", ["frobnicate"], "frobnicate"),
    ("recorder_node", ["--out", "{under_file}"], "--out"),
    ("tsr-report", ["{missing}"], "missing.mcap"),
    ("tsr-report", ["{corrupt}"], "corrupt.mcap"),
    ("tsr-report", ["{good}", "--out", "{under_file_dir}"], "--out"),
    ("tsr-report", ["{good}", "--out", "{afile}"], "--out"),
    ("tsr-report", ["{good}", "--out", "{proc}/rep"], "--out"),
    ("tsr-report", ["{good}", "--d", "nan"], "--d"),
    ("tsr-report", ["{good}", "--d", "0"], "--d"),
    ("tsr-report", ["{good}", "--d", "abc"], "--d"),
    ("tsr-report", ["{good}", "--input-topic", "/x"], "--input-topic"),
    ("tsr-report", ["{nostates}"], "/tsr/state"),
]


@pytest.mark.parametrize("script,args,named", CASES, ids=[f"{c[0]} {' '.join(c[1])}" for c in CASES])
def test_bad_input_is_one_line_exit_2(files, script, args, named):
    argv = [str(BIN / script)] + [a.format(**files) for a in args]
    before = sorted(p.name for p in files["dir"].iterdir())
    r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert named in lines[0], lines[0]
    assert sorted(p.name for p in files["dir"].iterdir()) == before  # nothing written (no report dir, no bag)


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only directories")
def test_out_into_read_only_directory(files, tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        for argv in ([str(BIN / "tsr-report"), str(files["good"]), "--out", str(ro / "rep")],
                     [str(BIN / "tsr-bag"), "recover", str(files["good"]), "--out", str(ro / "x.mcap")]):
            r = subprocess.run(argv, capture_output=True, text=True, timeout=60)
            assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--out" in r.stderr, r.stderr
    finally:
        ro.chmod(0o755)


def test_good_inputs_still_work(files, tmp_path):
    r = subprocess.run([str(BIN / "tsr-bag"), "info", str(files["good"])], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "Messages:          3" in r.stdout, r.stderr
    r = subprocess.run([str(BIN / "tsr-report"), str(files["good"]), "--out", str(tmp_path / "new" / "rep"),
                        "--no-figures", "--json"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "new" / "rep" / "summary.json").is_file()
