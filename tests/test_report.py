"""tsr-report on a synthetic bag whose metrics are known in closed form."""
import os
import tempfile

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", os.path.join(tempfile.gettempdir(), f"tsr_bag_test_log_{os.getpid()}"))

import json  # noqa: E402
import math  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

import tsr_msgs_py  # noqa: E402
from tsr_msgs_py import bag, report, views  # noqa: E402
from tsr_msgs_py import topics as T  # noqa: E402
from cdr_helpers import serialize  # noqa: E402

SRC_DIR = str(Path(tsr_msgs_py.__file__).resolve().parent.parent)
JS = "sensor_msgs/msg/JointState"

# Fake run: a straight-line plan from l = 1 m, theta = 0 to the capture point (l_f = 1000 sqrt 2,
# theta_f = 45 deg) over TF s, starting at sim time T0; states follow it with constant offsets.
T0, TF, DT = 2.0, 10.0, 0.1
L_F, TH_F = 1000.0 * math.sqrt(2.0), math.pi / 4
OFFSET = np.array([0.05, 0.0, 0.002, 0.0, -0.004, 0.0])  # dl, -, dtheta, -, dphi, -
# inputs: deploy 0.05 (inside), F_Bx 0.1, F_Bz -0.2 (on the limit) first half / 0 second half, F_M 0.25 (over)
N = int(round(TF / DT)) + 1


def plan():
    t = np.linspace(0.0, TF, 11)
    vl, vth = (L_F - 1.0) / TF, TH_F / TF
    x = np.column_stack([1.0 + vl * t, np.full_like(t, vl), vth * t, np.full_like(t, vth), 0 * t, 0 * t])
    xdot = np.column_stack([x[:, 1], 0 * t, x[:, 3], 0 * t, 0 * t, 0 * t])  # linear: Hermite is exact
    u = np.tile([0.0, 0.05, -0.05, 0.0], (t.size, 1))
    return views.Trajectory(t, x, u, xdot, {"model": "synthetic"}, start_time=T0)


def inputs(k):
    return np.array([0.05, 0.1, -0.2 if k < N // 2 else 0.0, 0.25])


def write_fake_bag(path, input_topic=T.COMMAND, state_bias=None, per_step=None):
    """state_bias: added to /tsr/state (a sensor), the truth then goes to /tsr/truth/state; per_step(w, k, t, x,
    ns): more messages per step."""
    traj = plan()
    with bag.BagWriter(path) as w:
        w.add_topic(T.TRAJECTORY, "trajectory_msgs/msg/JointTrajectory", T.TRAJECTORY_QOS)
        w.write(T.TRAJECTORY, None, serialize(traj.to_msg()), int(1e9))
        for k in range(N):
            t = T0 + k * DT
            x = traj.sample(t - T0)[0] + OFFSET
            ns = int(round(t * 1e9)) + int(2e9)
            w.write(T.STATE, JS, serialize(views.State(t, x if state_bias is None else x + state_bias).to_msg()), ns)
            if state_bias is not None:
                w.write(T.TRUTH_STATE, JS, serialize(views.State(t, x).to_msg()), ns + 1)
            w.write(input_topic, JS, serialize(views.Command(t, inputs(k)).to_msg()), ns + 1000)
            if per_step is not None:
                per_step(w, k, t, x, ns)
    return traj


def expected():
    dl, dth, dph = OFFSET[0], OFFSET[2], OFFSET[4]
    l, th = L_F + dl, TH_F + dth
    c = np.array([l * math.cos(th), -l * math.sin(th)])
    cap = np.array([1000.0, -1000.0])
    b = c + 0.3 * np.array([math.cos(dph), -math.sin(dph)])
    span = TF  # N - 1 intervals of DT; u_k held over [t_k, t_k+1)
    half = (N // 2) * DT  # F_Bz = -0.2 on the first N//2 intervals
    return {
        "C": float(np.linalg.norm(c - cap)),
        "C_closed": math.sqrt(l**2 + L_F**2 - 2 * l * L_F * math.cos(dth)),
        "B": float(np.linalg.norm(b - cap)),
        "fuel": {"F_Bx": 0.1 * span, "F_Bz": 0.2 * half, "F_M": 0.25 * span},
        "J": 0.5 * (0.1**2 + 0.25**2) * span + 0.5 * 0.2**2 * half,
        "sat": {"l_ddot0": 0.0, "F_Bx": 0.0, "F_Bz": 100.0 * (N // 2) / N, "F_M": 100.0},
    }


def test_pure_helpers():
    u = report.hold_inputs(np.array([0.0, 0.5, 1.0, 1.5]), np.array([1.0, 0.0]), np.array([[1, 1, 1, 1], [2, 2, 2, 2]]))
    assert u[:, 0].tolist() == [2, 2, 1, 1]  # sorted by stamp, held until the next one
    assert report.hold_inputs(np.array([0.0]), np.array([1.0]), np.ones((1, 4)))[0].tolist() == [0, 0, 0, 0]
    cf = report.cumulative_fuel(np.array([0.0, 1.0, 3.0]), np.array([[0, 1, -2, 0], [0, -1, 0, 0.5], [9, 9, 9, 9]]))
    assert cf.tolist() == [[0, 0, 0], [1, 2, 0], [3, 2, 1]]


def test_metrics_from_fake_bag_match_closed_form(tmp_path):
    path = tmp_path / "fake.mcap"
    write_fake_bag(path)
    s, run = report.report(path)
    e = expected()
    assert run.input_topic == T.COMMAND and s["state_count"] == N
    assert e["C"] == pytest.approx(e["C_closed"], rel=1e-9)
    assert s["final_error_C_m"] == pytest.approx(e["C"], rel=1e-6)
    assert s["final_error_B_m"] == pytest.approx(e["B"], rel=1e-6)
    for name, i in (("l", 0), ("theta", 2), ("phi", 4)):
        assert s[f"max_error_{name}"] == pytest.approx(abs(OFFSET[i]), abs=1e-7)
        assert s[f"rms_error_{name}"] == pytest.approx(abs(OFFSET[i]), abs=1e-7)
    for name, v in e["fuel"].items():
        assert s["fuel"][name] == pytest.approx(v, rel=1e-9), name
    assert s["fuel"]["total"] == pytest.approx(sum(e["fuel"].values()), rel=1e-9)
    assert s["fuel"]["J"] == pytest.approx(e["J"], rel=1e-9)
    for name, v in e["sat"].items():
        assert s["saturation_percent"][name] == pytest.approx(v), name
    cf = report.cumulative_fuel(run.t, run.u)
    assert cf[-1].tolist() == pytest.approx([s["fuel"][n] for n in report.THRUSTER_NAMES])


def test_applied_command_preferred_when_recorded(tmp_path):
    path = tmp_path / "applied.mcap"
    write_fake_bag(path, input_topic=T.APPLIED_COMMAND)
    s, run = report.report(path)
    assert run.input_topic == T.APPLIED_COMMAND and s["fuel"]["F_M"] == pytest.approx(0.25 * TF)


def test_cli_writes_figures_and_json(tmp_path):
    path = tmp_path / "fake.mcap"
    write_fake_bag(path)
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([SRC_DIR] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "tsr_msgs_py.report", str(path), "--out", str(out), "--json"],
                       env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["final_error_C_m"] == pytest.approx(expected()["C"], rel=1e-6)
    assert json.loads((out / "summary.json").read_text())["fuel"] == s["fuel"]
    for name in report.FIGURES:
        png = out / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000, name
    r = subprocess.run([sys.executable, "-m", "tsr_msgs_py.report", str(tmp_path / "none.mcap")], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "no such file" in r.stderr


def test_bag_without_states_is_a_clear_error(tmp_path):
    path = tmp_path / "empty.mcap"
    with bag.BagWriter(path) as w:
        w.add_topic(T.STATE, JS, T.STATE_QOS)
    with pytest.raises(bag.BagError, match="at least 2 messages on /tsr/state"):
        report.report(path)


def test_invalid_messages_are_skipped_and_counted_not_fatal(tmp_path):
    """One bad /tsr/command message (wrong joint names) and one undecodable one, in a bag whose inputs come from
    the applied command: the report is the same as without them and says what it skipped."""
    from sensor_msgs.msg import JointState

    clean = tmp_path / "clean.mcap"
    write_fake_bag(clean, input_topic=T.APPLIED_COMMAND)
    dirty = tmp_path / "dirty.mcap"
    write_fake_bag(dirty, input_topic=T.APPLIED_COMMAND)
    bad = JointState(name=["nope"], effort=[1.0])
    with bag.BagWriter(dirty.with_suffix(".tmp.mcap")) as w:  # copy, then append the two bad messages
        for m in bag.read_messages(dirty):
            w.write(m.topic, m.type, m.data, m.log_time_ns, m.publish_time_ns)
        w.write(T.COMMAND, JS, serialize(bad), int(3e9))
        w.write(T.COMMAND, JS, b"\x00\x01\x00\x00\xff\xff", int(3e9) + 1)
    dirty = dirty.with_suffix(".tmp.mcap")
    s_clean, _ = report.report(clean)
    s, run = report.report(dirty)
    assert s["skipped_messages"] == {T.COMMAND: 2} and s["skipped_messages_total"] == 2
    assert "command" in s["skipped_first_reason"][T.COMMAND]
    assert run.input_topic == T.APPLIED_COMMAND
    for key in ("final_error_C_m", "fuel", "saturation_percent", "max_error_l"):
        assert s[key] == s_clean[key], key
    assert "WARNING: skipped 2 invalid messages" in report.format_summary(s)
    assert s_clean["skipped_messages_total"] == 0 and s_clean["recorder_lost_total"] is None


def test_a_run_that_never_settles_gives_null_not_nan(tmp_path):
    path = tmp_path / "fake.mcap"
    write_fake_bag(path)  # C stays ~2.8 m off the plan: never within 0.05 m
    s, _ = report.report(path)
    assert math.isnan(s["settling_time_s"])
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([SRC_DIR] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "tsr_msgs_py.report", str(path), "--out", str(out), "--json",
                        "--no-figures"], env=env, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr

    def strict(text):
        def refuse(c):
            raise ValueError(f"not JSON: {c}")
        return json.loads(text, parse_constant=refuse)

    assert strict(r.stdout)["settling_time_s"] is None
    assert strict((out / "summary.json").read_text())["settling_time_s"] is None
    with pytest.raises(ValueError):
        json.dumps({"x": float("nan")}, allow_nan=False)
    assert report.to_json({"a": [float("inf"), np.float64(1.5), np.int64(2)]}) == '{"a": [null, 1.5, 2]}'


def test_truth_preferred_and_tether_figure_from_a_truth_plant_bag(tmp_path):
    """With /tsr/truth/state the metrics use the truth (the state topic is a measurement); the deployer's
    state and the tether marker give the tension / length figure and the tether shapes on the path."""
    from geometry_msgs.msg import Point
    from sensor_msgs.msg import JointState
    from visualization_msgs.msg import Marker

    path = tmp_path / "truth.mcap"

    def tether(w, k, t, x, ns):
        dep = JointState(name=["l0"], position=[x[0] + 0.1 * k], velocity=[x[1]], effort=[0.01 * k])
        dep.header.stamp = views.seconds_to_stamp(t)
        w.write(T.DEPLOYER_STATE, JS, serialize(dep), ns + 2000)
        marker = Marker()
        marker.header.stamp = views.seconds_to_stamp(t)
        c = (x[0] * math.cos(x[2]), -x[0] * math.sin(x[2]))
        marker.points = [Point(), Point(x=c[0] / 2, z=c[1] / 2 - 3.0), Point(x=c[0], z=c[1]),
                         Point(x=c[0] + 0.3, z=c[1])]
        w.write(T.TETHER_MARKER, "visualization_msgs/msg/Marker", serialize(marker), ns + 3000)

    write_fake_bag(path, state_bias=np.array([5.0, 0.0, 0.01, 0.0, 0.0, 0.0]), per_step=tether)  # a biased sensor
    summary, run = report.report(path)
    assert run.state_topic == T.TRUTH_STATE
    assert summary["final_error_C_m"] == pytest.approx(expected()["C"], rel=1e-9)
    assert run.deployer.shape == (N, 4) and run.deployer[-1, 3] == pytest.approx(0.01 * (N - 1))
    assert len(run.tether_shapes) == N and run.tether_shapes[0][1].shape == (3, 2)  # P, bead, C (B dropped)
    snaps = report._snapshots(run.tether_shapes, every_s=2.0)
    assert [round(t, 1) for t, _ in snaps] == [2.0, 4.0, 6.0, 8.0, 10.0, 12.0]
    paths = report.make_figures(run, tmp_path / "fig")
    assert (tmp_path / "fig" / report.TETHER_FIGURE) in paths
