"""The runner's errors are one line with the reason: unwritable bags, a quiet child's refusal, a stop signal
inside a child's imports; and the lockstep fault option maps to the plant's parameters."""
import subprocess
import sys
from pathlib import Path

import pytest

from test_sil_robustness import TSR_SIL, env, saved_plan  # noqa: F401 (fixtures)

TSR_CAMPAIGN = str(Path(sys.executable).with_name("tsr-campaign"))


@pytest.mark.parametrize("bag", ["/proc/x/y.mcap", "/proc/y.mcap"])
def test_a_bag_under_proc_is_one_line_and_exit_2(bag, saved_plan):  # noqa: F811
    res = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--bag", bag], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.startswith(f"tsr-sil: --bag {bag}: ") and res.stderr.count("\n") == 1, res.stderr
    assert "Traceback" not in res.stderr


def test_a_quiet_childs_one_line_refusal_is_kept(env, saved_plan):  # noqa: F811
    res = subprocess.run([TSR_SIL, "--plan", str(saved_plan), "--processes", "--quiet", "--plant-param",
                          "substeps=0"], env=env, capture_output=True, text=True, timeout=300)
    # since the RunSpec checks plant values by the plant's own table (merge of the spec branch), tsr-sil refuses
    # the value itself, in one line, before any child starts (the child's refusal path is no longer reached)
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "substeps=0" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_stop_signal_inside_an_extensions_import_ends_the_child_quietly(tmp_path):
    # numpy turns an interrupt inside its C import into "ImportError: Error importing numpy ...": it is a stop
    (tmp_path / "slow_import.py").write_text(
        "import os, signal\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "except KeyboardInterrupt:\n"
        "    raise ImportError('Error importing numpy: interrupted')\n")
    res = subprocess.run([sys.executable, "-m", "tsr_node_start", "slow_import"], capture_output=True, text=True,
                         timeout=60, env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)})
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    (tmp_path / "broken_import.py").write_text("raise ImportError('a real import error')\n")
    res = subprocess.run([sys.executable, "-m", "tsr_node_start", "broken_import"], capture_output=True, text=True,
                         timeout=60, env={**__import__("os").environ, "PYTHONPATH": str(tmp_path)})
    assert res.returncode != 0 and "a real import error" in res.stderr  # without a stop: reported as before


def test_the_hold_fault_is_a_named_option_off_by_default():
    from tsr_sil import sil

    args = sil.build_parser().parse_args([])
    values = sil.plant_values(*sil.validate(args), 100.0)
    assert values["lockstep_timeout_s"] == sil.STALL_TIMEOUT_S and "lockstep_timeout_action" not in values
    args = sil.build_parser().parse_args(["--hold-command-after", "0.5"])
    values = sil.plant_values(*sil.validate(args), 100.0)
    assert values["lockstep_timeout_action"] == "hold" and values["lockstep_timeout_s"] == 0.5
    for bad in (["--hold-command-after", "0"], ["--capture-tolerance", "-1"], ["--capture-tolerance", "nan"]):
        with pytest.raises(sil.UsageError):
            sil.validate(sil.build_parser().parse_args(bad))
