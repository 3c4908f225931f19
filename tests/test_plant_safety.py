"""Plant safety: a dead controller does not leave the thrusters on; warnings clear after recovery."""
import numpy as np
from rclpy.parameter import Parameter

from conftest import spin_until
from test_plant_node import make_graph
from tsr_msgs_py.views import Command, diagnostic_values


def test_hold_fault_a_silent_controller_gets_the_last_command_held_once_then_thrusters_off(ros_context):
    def controller(state):  # answers the first 5 states with thrust, then dies
        return Command(state.t, [0.0, 0.1, 0.1, 0.1]).to_msg() if state.t < 0.45 else None

    plant, ex, log, _ = make_graph(ros_context, controller, [Parameter("end_time_s", value=1.5),
                                                             Parameter("lockstep_timeout_s", value=0.05),
                                                             Parameter("lockstep_timeout_action", value="hold"),
                                                             Parameter("hold_command_periods", value=1)])
    plant.start()
    assert spin_until(ex, lambda: plant.done, 60)
    spin_until(ex, lambda: len(log["applied"]) >= 15, 5)
    applied = np.array(log["applied"])
    assert np.all(applied[:5, 1:] == 0.1)
    assert np.all(applied[5, 1:] == 0.1)  # one missed period: the last command is held
    assert np.all(applied[6:] == 0.0)  # then: thrusters off, no deploy acceleration
    assert plant.timeouts == 10
    assert any("thrusters off" in s.message for s in log["diag"])
    ex.shutdown()


def test_one_rejected_command_warns_and_the_warning_clears_after_recovery(ros_context):
    sent = {"bad": False}

    def controller(state):
        if state.t > 0.25 and not sent["bad"]:
            sent["bad"] = True
            msg = Command(state.t, [0.0] * 4).to_msg()
            msg.effort = [float("nan")] * 4
            pub.publish(msg)  # rejected; the good one follows
        return Command(state.t, [0.0, 0.0, 0.0, 0.0]).to_msg()

    plant, ex, log, pub = make_graph(ros_context, controller, [Parameter("end_time_s", value=4.0),
                                                               Parameter("diagnostics_period_s", value=0.5)])
    plant.start()
    assert spin_until(ex, lambda: plant.done, 60)
    spin_until(ex, lambda: any(s.message == "finished" for s in log["diag"]), 5)
    plant_diag = [s for s in log["diag"] if s.name == "tsr_plant"]
    assert any("rejected" in s.message for s in plant_diag)  # reported when it happened
    late = [s for s in plant_diag if float(diagnostic_values(s)["sim_time_s"]) >= 2.0 and s.message != "finished"]
    assert late and all(s.message == "running" for s in late), [s.message for s in late]
    assert int(diagnostic_values(plant_diag[-1])["rejected_commands"]) == 1  # the count remains
