"""Node executables at start-up (docs/nodes.md): a bad parameter or params file exits 2 with one stderr line
naming it; an int for a float parameter is taken; undeclared names are warned about; SIGINT / SIGTERM while
a node starts end it quietly with exit 0. The installed executables run as subprocesses, as `ros2 run` would."""
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter

from conftest import spin_until

PREFIX = Path(os.environ["AMENT_PREFIX_PATH"].split(os.pathsep)[0])
RUN_TIMEOUT_S = 120.0  # a refusal takes ~1 s; generous for a loaded machine


def lib_exe(package, executable):
    """lib/<package>/<executable>: what `ros2 run package executable` runs."""
    return str(PREFIX / "lib" / package / executable)


def bin_exe(executable):
    """bin/<executable>: the console script."""
    return str(Path(sys.executable).parent / executable)


def run(exe, *args):
    return subprocess.run([exe, *args], capture_output=True, text=True, timeout=RUN_TIMEOUT_S, cwd="/")


def assert_refused(out, *words):
    """Exit 2, one stderr line `<exe>: refused parameters: ...` containing every word, no traceback."""
    assert out.returncode == 2, out.stderr
    lines = out.stderr.splitlines()
    assert len(lines) == 1, out.stderr
    assert "refused parameters: " in lines[0] and all(w in lines[0] for w in words), lines[0]
    assert "Traceback" not in out.stderr + out.stdout


PLANT, CONTROLLER, PLANNER = (("tsr_plant", "plant_node"), ("tsr_controller", "controller_node"),
                              ("tsr_planner", "planner_node"))
BAD_PARAMETERS = [  # (package, executable), -p rules, words the refusal must contain
    (PLANT, ["substeps:=0"], ["substeps=0", "out of range [1, 10000]"]),
    (PLANT, ["control_period_s:=-1"], ["control_period_s=-1.0", "out of range"]),  # int taken, then range
    (PLANT, ["model_variant:=bogus"], ["model_variant='bogus'", "not one of"]),
    (PLANT, ["mu:=abc"], ["mu='abc'", "expected a float, got a string"]),
    (PLANT, ["substeps:=2.5"], ["substeps=2.5", "expected an integer, got a float"]),  # no float -> int
    (PLANT, ["autostart:=maybe"], ["autostart='maybe'", "expected a bool"]),
    (PLANT, ["deploy_accel_min:=0.5"], ["deploy_accel_min=0.5", "min 0.5 > max 0.1"]),  # across parameters
    (PLANT, ["substeps:=[1"], ["substeps", "not valid YAML"]),
    (CONTROLLER, ["k_pl:=-1"], ["k_pl=-1.0", "out of range [0, 1000]"]),
    (CONTROLLER, ["mode:=fuzzy"], ["mode='fuzzy'", "coordinated"]),
    (PLANNER, ["model:=bogus"], ["model='bogus'"]),
    (PLANNER, ["mesh_intervals:=0"], ["mesh_intervals=0", "out of range"]),
    (PLANNER, ["tf_s:=abc"], ["tf_s='abc'", "expected a float"]),
    (PLANNER, ["mesh_degree:=8", "degree_max:=4"], ["degree_max", "mesh_degree"]),
    (PLANNER, ["use_sim_time:=5"], ["use_sim_time"]),  # declared by rclpy itself
]


@pytest.mark.parametrize("exe, rules, words", BAD_PARAMETERS, ids=[" ".join(r) for _, r, _ in BAD_PARAMETERS])
def test_a_bad_parameter_exits_2_with_one_line_naming_it(exe, rules, words):
    args = ["--ros-args"] + [a for rule in rules for a in ("-p", rule)]
    assert_refused(run(lib_exe(*exe), *args), *words)


def test_console_scripts_refuse_the_same_way():
    assert_refused(run(bin_exe("plant_node"), "--ros-args", "-p", "substeps:=0"), "substeps=0", "out of range")
    assert_refused(run(bin_exe("planner_node"), "--ros-args", "-p", "model:=bogus"), "model='bogus'")


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return str(path)


def test_a_malformed_params_file_exits_2_naming_the_file_and_line(tmp_path):
    path = write(tmp_path, "plant.yaml", """\
        plant:
          ros__parameters:
            substeps: [1, 2
        """)
    assert_refused(run(lib_exe(*PLANT), "--ros-args", "--params-file", path), path, "not valid YAML", "line ")


def test_a_nonexistent_params_file_exits_2_naming_it(tmp_path):
    path = str(tmp_path / "missing.yaml")
    assert_refused(run(lib_exe(*CONTROLLER), "--ros-args", "--params-file", path), path, "No such file")
    # the recorder does not use spin_node; its executable checks params files the same way
    assert_refused(run(lib_exe("tsr_msgs_py", "recorder_node"), "--ros-args", "--params-file", path), path)


def test_a_params_file_that_is_not_a_mapping_exits_2(tmp_path):
    path = write(tmp_path, "list.yaml", "- substeps: 1\n")
    assert_refused(run(lib_exe(*PLANNER), "--ros-args", "--params-file", path), path, "expected a mapping")


def test_a_float_given_as_a_string_in_a_params_file_is_refused(tmp_path):
    path = write(tmp_path, "controller.yaml", """\
        controller:
          ros__parameters:
            k_pl: "0.5"
        """)
    assert_refused(run(lib_exe(*CONTROLLER), "--ros-args", "--params-file", path),
                   "k_pl='0.5'", "expected a float, got a string")


def stop(proc, sig=signal.SIGINT, timeout=RUN_TIMEOUT_S):
    """Send sig and collect (stdout, stderr); a process that does not stop is killed and fails the test."""
    proc.send_signal(sig)
    try:
        return proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        pytest.fail(f"did not stop on {signal.Signals(sig).name} within {timeout} s: {err[-2000:]}")


def test_an_int_for_a_float_is_taken_and_unknown_names_are_warned_about(ros_context, tmp_path):
    import rclpy
    from rcl_interfaces.msg import ParameterType
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient

    path = write(tmp_path, "controller.yaml", """\
        controller:
          ros__parameters:
            k_pl: 1
            k_pl_typo: 2.0
        """)
    proc = subprocess.Popen([lib_exe(*CONTROLLER), "--ros-args", "--params-file", path, "-p", "k_dl:=2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/")
    probe = rclpy.create_node("probe", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(probe)
    client = AsyncParameterClient(probe, "controller")
    try:
        assert spin_until(ex, lambda: client.services_are_ready() or proc.poll() is not None, RUN_TIMEOUT_S)
        assert proc.poll() is None, "controller_node exited"
        future = client.get_parameters(["k_pl", "k_dl"])
        assert spin_until(ex, future.done)
        values = future.result().values
    finally:
        out, err = stop(proc)
        ex.shutdown()
    assert [v.type for v in values] == [ParameterType.PARAMETER_DOUBLE] * 2
    assert [v.double_value for v in values] == [1.0, 2.0]
    assert proc.returncode == 0, err
    warnings = [line for line in err.splitlines() if "k_pl_typo" in line]
    assert len(warnings) == 1 and "WARN" in warnings[0] and "does not declare" in warnings[0], err
    assert "Traceback" not in err


def test_int_for_float_in_process(ros_context):
    from tsr_msgs_py.params import ParameterRefused
    from tsr_plant.plant_node import PlantNode
    from tsr_planner.planner_node import PlannerNode

    plant = PlantNode(context=ros_context, parameter_overrides=[Parameter("autostart", value=False),
                                                                Parameter("control_period_s", value=1)])
    value = plant.get_parameter("control_period_s")
    assert value.type_ == Parameter.Type.DOUBLE and value.value == 1.0 and plant.config.control_period_s == 1.0
    planner = PlannerNode(context=ros_context, parameter_overrides=[Parameter("tf_s", value=200)])
    assert planner.get_parameter("tf_s").type_ == Parameter.Type.DOUBLE
    with pytest.raises(ParameterRefused, match="substeps=2.5: expected an integer"):
        PlantNode(context=ros_context, parameter_overrides=[Parameter("substeps", value=2.5)])
    plant.destroy_node()
    planner.destroy_node()


def handler_installed(pid) -> bool:
    """The process catches SIGTERM: the executable's own stop handler is in place (Python leaves it default)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False
    caught = int(next(line for line in status.splitlines() if line.startswith("SigCgt:")).split()[1], 16)
    return bool(caught & (1 << (signal.SIGTERM - 1)))


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_while_the_planner_starts_exits_quietly(sig):
    started = time.monotonic()
    proc = subprocess.Popen([lib_exe(*PLANNER)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd="/")
    try:
        deadline = started + RUN_TIMEOUT_S
        while not handler_installed(proc.pid) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.005)  # polling a process state, not a timed assert
        assert handler_installed(proc.pid)
        time.sleep(max(0.0, started + 0.3 - time.monotonic()))  # ~0.3 s after the start: still importing
    finally:
        out, err = stop(proc, sig)
    # 0 from the executable's handler; killed by the signal itself if it lands inside rclpy's own handler
    # chain during init (rare; also quiet) — seen once as SIGINT after a SIGTERM (rclpy's chain ends in the
    # default SIGINT action), on a fresh-clone CI run. Never a traceback, never another exit status.
    assert proc.returncode in (0, -sig, -signal.SIGINT), err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


SLOW_START = """\
import sys, time
from tsr_msgs_py.node_main import spin_node

def make_node():
    print("building", flush=True)
    time.sleep(600)  # a long NLP build
    print("built", flush=True)

sys.exit(spin_node(make_node, "slow_node"))
"""


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_while_the_node_is_built_exits_quietly(sig):
    proc = subprocess.Popen([sys.executable, "-c", SLOW_START, "--ros-args"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline() == "building\n"
    finally:
        out, err = stop(proc, sig)
    assert proc.returncode == 0 and "built" not in out, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_stop_signal_while_the_node_module_imports_exits_quietly(tmp_path, sig):
    (tmp_path / "slow_import_node.py").write_text(
        "import time\nprint('importing', flush=True)\ntime.sleep(600)\ndef main():\n    print('main')\n")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-m", "tsr_node_start", "slow_import_node"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout.readline() == "importing\n"
    finally:
        out, err = stop(proc, sig)
    assert proc.returncode == 0 and "main" not in out, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
