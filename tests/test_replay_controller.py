"""Regression testing of a controller from a bag: replay the recorded states into a fresh controller
node (through `tsr-bag play`'s player) and compare its commands with the recorded ones."""
import threading
from pathlib import Path

import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from conftest import spin_until
from tsr_msgs_py import topics
from tsr_msgs_py.bag import BagReader, decode
from tsr_msgs_py.views import Command

BAG = Path(__file__).resolve().parents[1] / "bags" / "chapter_closed_loop.mcap"


def recorded_commands():
    out = {}
    for m in BagReader(BAG).messages([topics.COMMAND]):
        c = Command.from_msg(decode(m))
        out[round(c.t, 6)] = c.u
    return out


def test_replayed_states_give_the_recorded_commands(ros_context):
    import rclpy
    from sensor_msgs.msg import JointState
    from tsr_controller.controller_node import ControllerNode
    from tsr_msgs_py.bag_cli import play

    recorded = recorded_commands()
    assert len(recorded) > 2000
    ctrl = ControllerNode(context=ros_context, parameter_overrides=[Parameter("stale_timeout_s", value=60.0)])
    probe = rclpy.create_node("probe", context=ros_context)
    replayed = {}
    probe.create_subscription(JointState, topics.COMMAND,
                              lambda m: replayed.__setitem__(round(Command.from_msg(m).t, 6), Command.from_msg(m).u),
                              topics.COMMAND_QOS)  # as deep as the publisher: a probe behind under load loses nothing
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(ctrl)
    ex.add_node(probe)
    done = threading.Event()
    # the trajectory first (latched), then the states at half the recorded (wall-clock) speed
    player = threading.Thread(target=lambda: (play(BAG, rate=0, topics=[topics.TRAJECTORY], context=ros_context,
                                                   wait_for_subscribers=True, log=lambda *_: None),
                                              done.set()))
    player.start()
    assert spin_until(ex, lambda: done.is_set() and ctrl.trajectory is not None, 30)
    player.join()
    done.clear()
    player = threading.Thread(target=lambda: (play(BAG, rate=0.5, topics=[topics.STATE], context=ros_context,
                                                   wait_for_subscribers=True, log=lambda *_: None),
                                              done.set()))
    player.start()
    assert spin_until(ex, done.is_set, 120)
    spin_until(ex, lambda: False, 0.5)
    player.join()
    ex.shutdown()
    common = sorted(set(replayed) & set(recorded))
    assert len(common) >= 0.95 * len(recorded)
    diff = max(np.max(np.abs(replayed[t] - recorded[t])) for t in common)
    assert diff == 0.0  # the same law on the same inputs: bit-identical commands


def test_report_of_the_reference_bag(tmp_path):
    from tsr_msgs_py.report import make_figures, report

    summary, run = report(BAG)
    assert summary["final_error_C_m"] < 0.5  # the recorded run captured
    assert summary["max_error_theta"] > 0.08  # it started from the 5 deg deviation
    assert 0 < summary["fuel"]["total"] < 200
    assert summary["fuel"]["total"] == sum(summary["fuel"][k] for k in ("F_Bx", "F_Bz", "F_M"))
    figures = make_figures(run, tmp_path)
    assert len(figures) == 4 and all(p.stat().st_size > 10_000 for p in figures)
