"""Installation: executables resolve the way `ros2 run` does, start, and colcon builds the workspace."""
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("tsr_msgs_py", "tsr_plant", "tsr_planner", "tsr_controller", "tsr_sil")


def declared_executables():
    """(package, executable) for every ros2-run wrapper a package installs."""
    return [(pkg, exe.name) for pkg in PACKAGES for exe in sorted((REPO / "src" / pkg / "scripts").iterdir())]


def ros2_run_path(package, executable):
    """What `ros2 run` does: the package prefix from the ament index, then lib/<pkg>/<exe>, executable."""
    from ament_index_python.packages import get_package_prefix

    path = Path(get_package_prefix(package)) / "lib" / package / executable
    assert path.is_file(), f"{path} missing"
    assert os.access(path, os.X_OK), f"{path} not executable"
    return path


@pytest.mark.parametrize("package, executable", declared_executables())
def test_every_executable_resolves_like_ros2_run(package, executable):
    path = ros2_run_path(package, executable)
    assert path.read_text().startswith("#!/bin/sh")
    share = Path(os.environ["AMENT_PREFIX_PATH"].split(os.pathsep)[0]) / "share"
    assert (share / "ament_index/resource_index/packages" / package).is_file()
    assert (share / package / "package.xml").is_file()


CLI_EXECUTABLES = [("tsr_msgs_py", "tsr_bag"), ("tsr_msgs_py", "tsr_report"), ("tsr_planner", "tsr_plan"), ("tsr_sil", "tsr_sil"),
                   ("tsr_sil", "tsr_reproduce"), ("tsr_sil", "tsr_campaign"),
                   ("tsr_sil", "tsr_approach_figures")]

NODE_EXECUTABLES = [("tsr_plant", "plant_node", "plant"), ("tsr_controller", "controller_node", "controller"),
                    ("tsr_msgs_py", "recorder_node", "tsr_bag_recorder"), ("tsr_planner", "planner_node", "planner"),
                    ("tsr_msgs_py", "foxglove_bridge", "tsr_foxglove_bridge")]


@pytest.mark.parametrize("package, executable, node_name", NODE_EXECUTABLES)
def test_node_executables_join_the_graph_and_stop_on_sigint(ros_context, tmp_path, package, executable, node_name):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from conftest import spin_until

    extra = ["--out", str(tmp_path / "rec.mcap")] if executable == "recorder_node" else []
    node_name = f"{node_name}_{os.getpid()}"  # unique: another graph on the domain must not answer for it
    extra += (["--node-name", node_name] if executable == "recorder_node"
              else ["--ros-args", "-r", f"__node:={node_name}"])
    if executable == "foxglove_bridge":
        extra += ["-p", "port:=0"]  # any free port: another session may serve 8765
    proc = subprocess.Popen([str(ros2_run_path(package, executable)), *extra], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    probe = rclpy.create_node("probe", context=ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(probe)
    try:
        found = spin_until(ex, lambda: node_name in probe.get_node_names() or proc.poll() is not None, 30)
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        ex.shutdown()
    assert found and proc.returncode == 0, out


@pytest.mark.parametrize("package, executable", CLI_EXECUTABLES)
def test_command_line_tools_start_and_print_help(package, executable):
    out = subprocess.run([str(ros2_run_path(package, executable)), "--help"], capture_output=True, text=True,
                         timeout=60, cwd="/")
    assert out.returncode == 0, out.stderr
    assert "usage" in out.stdout.lower()


def test_plant_node_starts_publishes_and_stops_on_sigint(ros_context):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from conftest import spin_until
    from tsr_msgs_py import topics

    exe = ros2_run_path("tsr_plant", "plant_node")
    share = Path(os.environ["AMENT_PREFIX_PATH"].split(os.pathsep)[0]) / "share/tsr_plant/config/plant.yaml"
    proc = subprocess.Popen([str(exe), "--ros-args", "--params-file", str(share), "-p", "lockstep_timeout_s:=0.01",
                             "-p", "lockstep_timeout_action:=hold", "-p", "end_time_s:=1000.0"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, cwd="/")
    node = rclpy.create_node("probe", context=ros_context)
    got = []
    node.create_subscription(JointState, topics.STATE, got.append, topics.STATE_QOS)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(node)
    try:
        assert spin_until(ex, lambda: len(got) >= 3, 30), "no state from plant_node"
    finally:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        ex.shutdown()
    assert proc.returncode == 0, out
    assert "stopped at t=" in out
    assert list(got[0].name) == ["tether_length", "tether_angle", "attitude"]


def test_bad_parameters_make_plant_node_exit_with_the_reason():
    exe = ros2_run_path("tsr_plant", "plant_node")
    out = subprocess.run([str(exe), "--ros-args", "-p", "model_variant:=lumped"], capture_output=True, text=True,
                         timeout=60, cwd="/")
    assert out.returncode == 2
    assert "refused parameters" in out.stderr and "lumped" in out.stderr


@pytest.mark.skipif(shutil.which("colcon", path=str(Path(sys.executable).parent)) is None,
                    reason="colcon-common-extensions not installed")
def test_colcon_builds_the_workspace(tmp_path):
    colcon = str(Path(sys.executable).parent / "colcon")
    listing = subprocess.run([colcon, "list", "--base-paths", str(REPO / "src")], capture_output=True, text=True,
                             timeout=120, cwd=tmp_path)
    assert listing.returncode == 0, listing.stderr
    for pkg in PACKAGES:
        assert f"{pkg}\t" in listing.stdout and "(ros.ament_python)" in listing.stdout, listing.stdout
    build = subprocess.run([colcon, "build", "--base-paths", str(REPO / "src"), "--build-base", "build",
                            "--install-base", "install"], capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert build.returncode == 0, build.stdout + build.stderr
    for pkg, exe in declared_executables():
        path = tmp_path / "install" / pkg / "lib" / pkg / exe
        assert path.is_file() and os.access(path, os.X_OK), path
        assert (tmp_path / "install" / pkg / "share/ament_index/resource_index/packages" / pkg).is_file()


@pytest.mark.parametrize("package", PACKAGES)
def test_package_xml_declares_every_ros_package_it_imports(package):
    import re
    import xml.etree.ElementTree as ET

    declared = {e.text for e in ET.parse(REPO / "src" / package / "package.xml").getroot() if e.tag.endswith("depend")}
    share = Path(sys.prefix) / "share"
    imported = set()
    for py in (REPO / "src" / package / package).glob("*.py"):
        imported |= set(re.findall(r"^\s*(?:from|import) ([a-z_0-9]+)", py.read_text(), re.M))
    ros_packages = {name for name in imported if (share / name / "package.xml").is_file() and name != package}
    assert ros_packages <= declared, f"{package}/package.xml lacks {sorted(ros_packages - declared)}"


@pytest.mark.parametrize("package, module, table, yaml_name", [
    ("tsr_plant", "tsr_plant.plant_node", "PARAMS", "plant.yaml"),
    ("tsr_controller", "tsr_controller.controller_node", "PARAMS", "controller.yaml"),
    ("tsr_planner", "tsr_planner.planner_node", "PARAMS", "planner.yaml"),
])
def test_installed_yaml_files_match_the_declared_parameters(package, module, table, yaml_name):
    import importlib

    import yaml
    from ament_index_python.packages import get_package_share_directory

    data = yaml.safe_load((Path(get_package_share_directory(package)) / "config" / yaml_name).read_text())
    (values,) = [v["ros__parameters"] for v in data.values()]
    specs = getattr(importlib.import_module(module), table)
    defaults = {s.name: s.default for s in specs if hasattr(s, "name")} | {s[0]: s[1] for s in specs
                                                                          if not hasattr(s, "name")}
    from tsr_plant.physical_params import PHYSICAL_NAMES, PHYSICAL_PARAMS
    physical = yaml.safe_load((Path(get_package_share_directory("tsr_plant")) / "config" / "physical.yaml")
                              .read_text())["/**"]["ros__parameters"]
    assert physical == pytest.approx({s.name: s.default for s in PHYSICAL_PARAMS})
    # every node declares the physical table; its own YAML holds the rest (physical.yaml is the one source)
    assert set(PHYSICAL_NAMES) <= set(defaults) and not set(PHYSICAL_NAMES) & set(values)
    defaults = {k: v for k, v in defaults.items() if k not in PHYSICAL_NAMES}
    assert set(values) == set(defaults)
    for name, value in values.items():
        assert value == pytest.approx(defaults[name]) if isinstance(value, float) else value == defaults[name], name
