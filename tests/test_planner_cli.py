"""tsr-plan (installed console script) rejects bad input before solving: exit 2, one line on stderr naming the input."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

TSR_PLAN = str(Path(sys.prefix) / "bin" / "tsr-plan")


def _run(*args, timeout=60):
    return subprocess.run([TSR_PLAN, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ, PYTHONWARNINGS="ignore"))


def _assert_rejected(proc, *words):
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("tsr-plan: error: ")
    assert "Traceback" not in proc.stderr and "mesh iteration" not in proc.stderr  # nothing was solved
    assert proc.stdout == ""
    for w in words:
        assert w in lines[0], (w, lines[0])


def test_out_in_a_missing_directory_is_rejected_before_the_solve(tmp_path):
    target = tmp_path / "missing" / "plan.npz"
    _assert_rejected(_run("--model", "rod", "--out", str(target)), "--out", "does not exist")
    assert not target.parent.exists()


def test_out_that_cannot_be_written_is_rejected(tmp_path):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    _assert_rejected(_run("--out", str(a_file / "plan.npz")), "--out")  # parent is a file
    _assert_rejected(_run("--out", str(tmp_path)), "--out", "is a directory")
    _assert_rejected(_run("--out", "/proc/tsr_plan_test.npz"), "--out", "cannot write")  # (even for root)


@pytest.mark.parametrize("args, words", [
    (["--tf", "nan"], ["--tf", "finite"]),
    (["--tf", "-5"], ["--tf=-5", "[1, 5000]"]),
    (["--tf", "1e9"], ["--tf"]),
    (["--tf", "abc"], ["--tf", "abc"]),
    (["--min-tension", "nan"], ["--min-tension", "finite"]),
    (["--min-tension", "100"], ["--min-tension=100", "N"]),
    (["--min-tension", "-1"], ["--min-tension"]),
    (["--tol", "0"], ["--tol"]),
    (["--time-weight", "inf"], ["--time-weight"]),
    (["--max-wall-time", "0"], ["--max-wall-time"]),
    (["--dt", "-1"], ["--dt"]),
    (["--cost", "time"], ["--cost", "time"]),
    (["--model", "spring"], ["--model", "spring"]),
    (["--bogus"], ["--bogus"]),
])
def test_bad_numbers_and_choices_are_one_line_errors(args, words):
    _assert_rejected(_run(*args), *words)


def test_good_arguments_still_plan(tmp_path):
    out = tmp_path / "plan.npz"
    proc = _run("--model", "rod", "--tol", "1e-4", "--json", "--quiet", "--out", str(out), timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert out.is_file() and '"status":"success"' in proc.stdout
