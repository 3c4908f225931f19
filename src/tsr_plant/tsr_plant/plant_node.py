"""ROS 2 shell around the plant: parameters, /clock, state out, commands in, diagnostics."""
from __future__ import annotations

import math
import sys
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rcl_interfaces.msg import SetParametersResult

from tsr_msgs_py import topics
from tsr_msgs_py.node_main import spin_node
from tsr_msgs_py.params import declare_parameters
from tsr_msgs_py.views import (DIAG_ERROR, DIAG_OK, DIAG_WARN, Command, State, ValidationError,
                               make_diagnostic_array, make_diagnostic_status, seconds_to_stamp,
                               stamp_to_nanoseconds)

from . import actuators, model
from .plant_core import Plant
from .navigation import NavSensor
from .plant_params import (PARAMS, config_from_values, nav_sensor_config_from_values,  # noqa: F401  (ROS-free)
                           sensor_config_from_values)
from .sensors import Sensor

# what may change while the plant runs (the watchdog reads the timeout at every tick)
RUNTIME_PARAMS = ("publish_visualization", "visualization_period_s", "diagnostics_period_s", "lockstep_timeout_s",
                  "publish_navigation")


def _preload_type_support() -> None:
    """Load the message and service type supports the node (and rclpy's parameter services) use; they take
    ~0.5 s of imports that would otherwise run after the node has joined the graph."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry
    from rcl_interfaces import msg as rcl_msg, srv as rcl_srv
    from rclpy.type_support import check_for_type_support
    from rosgraph_msgs.msg import Clock as ClockMsg
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from visualization_msgs.msg import Marker

    for t in (DiagnosticArray, PoseStamped, Odometry, ClockMsg, JointState, Trigger, Marker, rcl_msg.ParameterEvent,
              rcl_srv.DescribeParameters, rcl_srv.GetParameters, rcl_srv.GetParameterTypes, rcl_srv.ListParameters,
              rcl_srv.SetParameters, rcl_srv.SetParametersAtomically):
        check_for_type_support(t)


class PlantNode(Node):
    """Publishes /clock and the state every control period; steps on commands (lockstep) or a timer."""

    def __init__(self, name: str = "plant", **kwargs):
        _preload_type_support()  # before the node is visible: the rest of the start-up is then short
        super().__init__(name, **kwargs)
        self._values = declare_parameters(self, PARAMS)
        self.config = config_from_values(self._values)  # defaults and overrides must be valid
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.plant = Plant(self.config)
        self.sensor = Sensor(sensor_config_from_values(self._values))
        self._ideal_sensor = self.sensor.config.ideal  # measurement = truth, bit for bit: skip the model
        # navigation + deployer readings: sampled every period whoever listens (a seeded stream, as the core loop)
        self.nav_sensor = NavSensor(nav_sensor_config_from_values(self._values))
        self.actuators = actuators.Actuators(actuators.config_from_values(self._values))  # errors, faults, drops
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped
        from rosgraph_msgs.msg import Clock as ClockMsg
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger
        from visualization_msgs.msg import Marker

        self._ClockMsg, self._PoseStamped, self._Marker = ClockMsg, PoseStamped, Marker
        self.state_pub = self.create_publisher(JointState, topics.STATE, topics.STATE_QOS)
        self.truth_pub = self.create_publisher(JointState, topics.TRUTH_STATE, topics.STATE_QOS)
        self.deployer_pub = self.create_publisher(JointState, topics.DEPLOYER_STATE, topics.STATE_QOS)
        from nav_msgs.msg import Odometry
        self.nav_pub = self.create_publisher(Odometry, topics.NAV_ODOMETRY, topics.STATE_QOS)
        self._JointState = JointState
        self.measured = self.plant.x.copy()  # last measurement published on /tsr/state
        self.applied_pub = self.create_publisher(JointState, topics.APPLIED_COMMAND, topics.COMMAND_QOS)
        self.clock_pub = self.create_publisher(ClockMsg, topics.CLOCK, topics.CLOCK_QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.DIAGNOSTICS_QOS)
        self.status_pub = self.create_publisher(DiagnosticArray, topics.PLANT_STATUS, topics.STATUS_QOS)
        self.pose_pub = self.create_publisher(PoseStamped, topics.ROBOT_POSE, topics.VIS_QOS)
        self.marker_pub = self.create_publisher(Marker, topics.TETHER_MARKER, topics.VIS_QOS)
        self.create_subscription(JointState, topics.COMMAND, self._on_command, topics.COMMAND_QOS)
        self.create_service(Trigger, topics.PLANT_START_SERVICE, self._on_start)

        self.u_hold = np.zeros(4)  # last valid command; zero until one arrives
        self.pending: Command | None = None
        self.rejected = 0
        self.missed_commands = 0  # lockstep timeouts in a row
        self._last_vis_ns = -1
        self.timeouts = 0
        self.last_error = ""
        self.running = False
        self.done = False
        self._last_diag_ns = -1
        self._last_publish_wall = 0.0
        self._wait_ticks = 0  # watchdog ticks since the last state was published
        self._watchdog_period_s = 0.05
        self._timer = None
        self._publish_status(DIAG_OK, "waiting for start" if not self._values["autostart"] else "running")
        if self._values["autostart"]:
            self.start()

    # --- parameters -----------------------------------------------------------------------------
    def _on_set_parameters(self, params) -> SetParametersResult:
        proposed = dict(self._values)
        proposed.update({p.name: p.value for p in params})
        try:
            config_from_values(proposed)
        except (model.ModelError, TypeError, KeyError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        if self.done:
            return SetParametersResult(successful=False, reason="the run has finished; start a new plant node")
        if self.running and any(p.name not in RUNTIME_PARAMS for p in params):
            return SetParametersResult(successful=False,
                                       reason=f"only {', '.join(RUNTIME_PARAMS)} can change while running")
        self._values = proposed
        self.config = config_from_values(proposed)
        if not self.running:
            self.plant = Plant(self.config)
            self.sensor = Sensor(sensor_config_from_values(proposed))
            self._ideal_sensor = self.sensor.config.ideal
            self.nav_sensor = NavSensor(nav_sensor_config_from_values(proposed))
            self.actuators = actuators.Actuators(actuators.config_from_values(proposed))
        return SetParametersResult(successful=True)

    # --- run control ----------------------------------------------------------------------------
    def start(self) -> None:
        if self.running or self.done:
            return
        self.running = True
        cfg = self.config
        if cfg.timing_mode == "lockstep":
            period = self._watchdog_period_s = min(cfg.lockstep_timeout_s / 4, 0.05)
            self._timer = self.create_timer(period, self._lockstep_watchdog, clock=self._steady)
        else:
            rtf = cfg.real_time_factor
            period = cfg.control_period_s / rtf if rtf > 0 else 1e-4
            self._timer = self.create_timer(period, self._free_tick, clock=self._steady)
        self._publish_status(DIAG_OK, "running")
        self._publish_state()

    def _on_start(self, request, response):
        if self.done:
            response.success, response.message = False, "the run has finished"
        else:
            self.start()
            response.success, response.message = True, f"running at t={self.plant.t:.3f} s"
        return response

    # --- commands -------------------------------------------------------------------------------
    def _on_command(self, msg) -> None:
        try:
            cmd = Command.from_msg(msg)
        except ValidationError as exc:
            self._reject(f"command rejected: {exc}")
            return
        stamp_ns = stamp_to_nanoseconds(msg.header.stamp)
        if self.config.timing_mode == "free":
            self.u_hold = cmd.u
            return
        if stamp_ns < self.plant.t_ns:
            return  # a late answer to a state already stepped past (after a timeout): ignore
        if stamp_ns > self.plant.t_ns:
            self._reject(f"command stamped {stamp_ns * 1e-9:.3f} s is ahead of the plant time {self.plant.t:.3f} s")
            return
        if self.actuators.accept():  # a dropped command (fault model): the plant holds the last one
            self.u_hold = cmd.u
        self.missed_commands = 0
        self.last_error = ""  # a valid command on time: earlier warnings are over (their counters remain)
        if self.running and not self.done:
            self._step()

    def _reject(self, reason: str) -> None:
        self.rejected += 1
        self.last_error = reason
        self.get_logger().warning(f"{reason}; holding the last valid command {self.u_hold.tolist()}")
        self._publish_diagnostics(DIAG_WARN, reason)

    # --- stepping -------------------------------------------------------------------------------
    def _lockstep_watchdog(self) -> None:
        """Steady-clock tick while the plant waits for the command for t_k. The wait counts as over only when
        both the wall time and the ticks seen since the last state reach lockstep_timeout_s: a process that was
        stopped (SIGSTOP, no ticks) does not count its pause as the controller's silence."""
        if self.done:
            return
        self._wait_ticks += 1
        timeout = self.config.lockstep_timeout_s
        if (self._wait_ticks * self._watchdog_period_s < timeout
                or time.monotonic() - self._last_publish_wall <= timeout):
            return
        self._wait_ticks = 0
        self.timeouts += 1
        self.missed_commands += 1
        reason = f"no command for t={self.plant.t:.3f} s within {timeout:g} s"
        if self.config.lockstep_timeout_action == "fail":
            # the plant never advances without its command: the run ends here, with the reason
            self.done = True
            self.last_error = reason
            self.get_logger().error(f"stalled: {reason}")
            self._publish_diagnostics(DIAG_ERROR, f"stalled: {reason}")
            self._publish_status(DIAG_ERROR, f"stalled: {reason}")
            return
        # action hold (fault injection): step with the held command
        if self.missed_commands > self._values["hold_command_periods"]:
            # the controller is gone: thrusters off, the deployer keeps its rate (no acceleration)
            self.u_hold = np.zeros(4)
            reason += f" ({self.missed_commands} in a row): no controller, thrusters off"
        self.last_error = reason
        self.get_logger().warning(f"{reason}; applying {self.u_hold.tolist()}")
        self._publish_diagnostics(DIAG_WARN, reason)
        self._step()

    def _free_tick(self) -> None:
        if not self.done:
            self._step()

    def _step(self) -> None:
        try:
            applied, mask = self.plant.advance(self.actuators.apply(self.plant.t, self.u_hold))
        except FloatingPointError as exc:
            self.done = True
            self.last_error = str(exc)
            self.get_logger().error(str(exc))
            self._publish_status(DIAG_ERROR, f"diverged: {exc}")
            return
        self.applied_pub.publish(Command(self.plant.t - self.config.control_period_s, applied).to_msg())
        if mask.any():
            self.last_error = f"input saturated on {[n for n, m in zip(model.INPUT_NAMES, mask) if m]}"
        if self.plant.beads is not None:
            if self.plant.slack_steps == 1 and np.any(self.plant.beads.tension_min <= 0):
                rep = self.plant.tether_state()
                reason = (f"tether slack at t={self.plant.t:.1f} s: {rep['slack_segments']} of "
                          f"{rep['n_beads_active'] + 1} segments without tension, bow {rep['max_bow_m']:.2f} m, "
                          f"|PC| {rep['chord_length_m']:.2f} m vs paid out {rep['paid_out_length_m']:.2f} m")
                self.get_logger().warning(reason)
                self._publish_diagnostics(DIAG_WARN, reason)
        elif self.plant.slack_steps == 1 and self.plant.tension < 0:
            reason = (f"tether tension {self.plant.tension:.4f} N < 0 at t={self.plant.t:.1f} s: the straight "
                      "tether would have to push (slack)")
            self.get_logger().warning(reason)
            self._publish_diagnostics(DIAG_WARN, reason)
        self._publish_state()
        if self.plant.finished:
            self.done = True
            self._publish_status(DIAG_OK, f"finished at t={self.plant.t:.3f} s")
            self._publish_diagnostics(DIAG_OK, "finished")
            self.get_logger().info(f"scenario end reached at t={self.plant.t:.3f} s; x={self.plant.x.tolist()}")

    def _publish_state(self) -> None:
        plant = self.plant
        t = plant.t
        clock = self._ClockMsg()
        clock.clock = seconds_to_stamp(t)
        self.clock_pub.publish(clock)
        self.measured = plant.x if self._ideal_sensor else self.sensor.measure(plant.x)
        # the readings of this period before its state: a lockstep controller answering the state has them
        self._publish_readings()
        self.state_pub.publish(State(t, self.measured).to_msg())
        # the truth stream costs a publish: only when someone listens (the recorder does)
        if self.truth_pub.get_subscription_count():
            self.truth_pub.publish(State(t, plant.x).to_msg())
        if self._values["publish_visualization"]:
            vis_ns = int(round(self._values["visualization_period_s"] * 1e9))
            if vis_ns <= 0 or self._last_vis_ns < 0 or plant.t_ns - self._last_vis_ns >= vis_ns or plant.finished:
                self._last_vis_ns = plant.t_ns
                self._publish_visualization(t, plant.x)
        period_ns = int(round(self._values["diagnostics_period_s"] * 1e9))
        if self._last_diag_ns < 0 or plant.t_ns - self._last_diag_ns >= period_ns:
            self._publish_diagnostics(DIAG_OK if not self.last_error else DIAG_WARN,
                                      self.last_error or "running")
        self._last_publish_wall = time.monotonic()
        self._wait_ticks = 0

    def _publish_visualization(self, t: float, x: np.ndarray) -> None:
        from geometry_msgs.msg import Point

        c, b = model.point_C(x), model.point_B(x, self.config.params.d)
        pose = self._PoseStamped()
        pose.header.stamp = seconds_to_stamp(t)
        pose.header.frame_id = "orbital"
        pose.pose.position.x, pose.pose.position.z = float(b[0]), float(b[1])
        # x_B = (cos phi, 0, -sin phi): a rotation by +phi about y
        pose.pose.orientation.y, pose.pose.orientation.w = math.sin(x[4] / 2), math.cos(x[4] / 2)
        self.pose_pub.publish(pose)
        marker = self._Marker()
        marker.header = pose.header
        marker.ns, marker.id, marker.type, marker.action = "tether", 0, self._Marker.LINE_STRIP, self._Marker.ADD
        marker.scale.x = 2.0
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = 0.9, 0.6, 0.1, 1.0
        marker.pose.orientation.w = 1.0
        # P, every bead (beads plant), C, B: Foxglove draws the real line
        marker.points = [Point(x=float(px), z=float(pz)) for px, pz in self.plant.tether_points()]
        marker.points.append(Point(x=float(b[0]), z=float(b[1])))
        self.marker_pub.publish(marker)

    def _publish_diagnostics(self, level: int, message: str) -> None:
        plant = self.plant
        self._last_diag_ns = plant.t_ns
        values = {"sim_time_s": plant.t, "steps": plant.k, "rejected_commands": self.rejected,
                  "lockstep_timeouts": self.timeouts, "held_command": self.u_hold.tolist(),
                  "model_variant": self.config.variant, "timing_mode": self.config.timing_mode}
        for name, n in zip(model.INPUT_NAMES, plant.saturated_steps):
            values[f"saturated_steps_{name}"] = int(n)
        values.update(tether_tension_N=plant.tension, min_tether_tension_N=plant.min_tension,
                      slack_steps=int(plant.slack_steps))
        values.update(self._tether_values())
        if not self.sensor.config.ideal:
            values.update(sensor_latency_periods=self.sensor.config.latency_periods,
                          sensor_noise_std=list(self.sensor.config.noise_std), sensor_bias=list(self.sensor.config.bias))
        status = make_diagnostic_status("tsr_plant", level, message, values)
        self.diag_pub.publish(make_diagnostic_array(plant.t, [status]))

    def _publish_status(self, level: int, message: str) -> None:
        values = {"sim_time_s": self.plant.t, "state": self.plant.x.tolist(), "done": self.done,
                  "slack_steps": self.plant.slack_steps, "steps": self.plant.k,
                  "min_tether_tension_N": float(self.plant.min_tension), "dropped_commands": self.actuators.dropped}
        if self.plant.beads is not None:
            values.update(self._tether_values())
            values.update({f"run_{k}": v for k, v in self.plant.tether_stats.items()})
        self.status_pub.publish(make_diagnostic_array(self.plant.t, [make_diagnostic_status(
            "tsr_plant/run", level, message, values)]))


    def _tether_values(self) -> dict:
        """Tether report for diagnostics/status: tension at C and P, slack, bow, paid-out vs |PC|."""
        rep = self.plant.tether_state()
        keys = ("tension_C_N", "tension_P_N", "slack", "max_bow_m", "paid_out_length_m", "paid_out_rate_mps",
                "chord_length_m")
        out = {k: rep[k] for k in keys}
        if self.plant.beads is not None:
            out.update(n_beads_active=rep["n_beads_active"], slack_segments=rep["slack_segments"],
                       max_strain=rep["max_strain"], tether_mass_kg=rep["tether_mass_kg"])
        return out

    def _publish_readings(self) -> None:
        """The navigation reading (nav_msgs/Odometry) and the deployer's (sensor_msgs/JointState, joint l0:
        paid-out length, rate, tension at the reel) of this period, each stamped with its sample time
        (tsr_plant.navigation.NavSensor: noise, bias, latency, seeded by sensor_seed). Sampled every period;
        published every period with publish_navigation, else only while someone subscribes."""
        from tsr_msgs_py.nav_views import DeployerState, Odometry

        nav, dep = self.nav_sensor.measure_plant(self.plant)
        always = self._values["publish_navigation"]
        if always or self.nav_pub.get_subscription_count():
            self.nav_pub.publish(Odometry(nav.t_s, nav.r_C, nav.v_C, nav.phi, nav.phi_dot).to_msg())
        if always or self.deployer_pub.get_subscription_count():
            self.deployer_pub.publish(DeployerState(dep.t_s, dep.l0, dep.l0_dot, dep.tension_P).to_msg())


def main(argv=None) -> int:
    return spin_node(PlantNode, "plant_node", (model.ModelError,), argv, events=True,
                     on_stop=lambda n: print(f"plant_node: stopped at t={n.plant.t:.3f} s after {n.plant.k} steps",
                                             file=sys.stderr))


if __name__ == "__main__":
    sys.exit(main())
