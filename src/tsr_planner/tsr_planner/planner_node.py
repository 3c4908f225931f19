"""ROS 2 node "planner": serves minimum-fuel approach trajectories (thin wrapper over tsr_planner.planner).

Services (std_srvs/Trigger):
  topics.PLAN_SERVICE    plan from the scenario's initial state (cold start)
  topics.REPLAN_SERVICE  replan from the latest topics.STATE message, warm-started from the last plan; the new
                         trajectory's t = 0 is that state's time (Trajectory.start_time / header stamp)
Publications (latched, transient_local):
  topics.TRAJECTORY      trajectory_msgs/JointTrajectory (views.Trajectory), resampled every trajectory_dt_s
  topics.PLANNER_STATUS  diagnostic_msgs/DiagnosticArray: status, reason, cost, tf, solve time, iterations, mesh, model
Solves run in a worker thread; the service callbacks are coroutines in a ReentrantCallbackGroup that await the
worker, so a SingleThreadedExecutor keeps serving other callbacks (state, parameters, a "busy" answer to a second
request) during a solve. A failed request leaves the last valid trajectory published.
"""
from __future__ import annotations

import math
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from tsr_msgs_py import topics, views
from tsr_msgs_py.params import declare_checked
from tsr_plant import scenario
from tsr_plant.model import ModelError
from tsr_plant.physical_params import PHYSICAL_PARAMS, model_params

from .planner import Planner, PlanResult
from .problem import DEFAULT_TF_S, PlannerConfig, PlannerConfigError
from . import receding

STATUS_NAME = "tsr_planner"


def _float(name, default, lo, hi, text):
    return name, float(default), ParameterDescriptor(
        description=text, floating_point_range=[FloatingPointRange(from_value=float(lo), to_value=float(hi))])


def _int(name, default, lo, hi, text):
    return name, int(default), ParameterDescriptor(
        description=text, integer_range=[IntegerRange(from_value=int(lo), to_value=int(hi), step=1)])


def _other(name, default, text):
    return name, default, ParameterDescriptor(description=text)


_D = PlannerConfig()
PARAMETERS = [
    # what the planner believes about the robot, tether and orbit: tsr_plant.physical_params (one table)
    *[_float(spec.name, spec.default, *spec.range, spec.description) for spec in PHYSICAL_PARAMS],
    _other("scenario", "chapter", "scenario of the boundary conditions (only 'chapter', section 5.3)"),
    _other("model", _D.model, "model variant: coupled | chapter | rod"),
    _other("cost", _D.cost, "objective: energy (int 1/2 sum F^2 dt, the chapter's eq. 5.31) | fuel (int sum |F| dt, "
           "propellant; |F| smoothed over fuel_smoothing_N)"),
    _other("initial_deviation", False, "plan service starts from the chapter's deviated state (l0+0.1 m, th0+5 deg)"),
    _float("deploy_accel_min", _D.deploy_accel_min, -1.0, 1.0, "lower deploy acceleration bound [m/s^2]"),
    _float("deploy_accel_max", _D.deploy_accel_max, -1.0, 1.0, "upper deploy acceleration bound [m/s^2]"),
    _float("thrust_max", _D.thrust_max, 1e-4, 1.0, "bound on |F_Bx|, |F_Bz|, |F_M| [N]"),
    _float("phi_max_deg", math.degrees(_D.phi_max), 1e-3, 45.0, "attitude bound |phi| <= phi_max_deg [deg]"),
    _other("free_tf", _D.free_tf, "free final time with cost time_weight per second (else fixed tf_s)"),
    _float("tf_s", DEFAULT_TF_S, 1.0, 5000.0, "fixed final time of the plan service [s] (free tf: initial guess)"),
    _float("time_weight", _D.time_weight, 0.0, 100.0, "free tf: cost per second of flight [N^2]"),
    _float("deploy_reg_weight", _D.deploy_reg_weight, 0.0, 100.0, "regularization eps of int l_ddot0^2 dt"),
    _int("mesh_intervals", _D.mesh_intervals, 1, 200, "initial mesh: number of intervals"),
    _int("mesh_degree", _D.mesh_degree, 2, 20, "initial mesh: LGR degree per interval"),
    _int("degree_max", _D.degree_max, 2, 20, "refinement: max degree before an interval is split"),
    _float("mesh_tolerance", _D.mesh_tolerance, 1e-9, 0.1, "refinement stops when max relative error <= this"),
    _int("max_refinements", _D.max_refinements, 0, 50, "max mesh refinement iterations"),
    _float("max_wall_time_s", _D.max_wall_time_s, 0.05, 600.0,
           "wall-time limit per solve [s] (cost fuel: ~120 s needed)"),
    _float("min_tether_tension_N", -1.0, -1.0, 10.0, "keep the tether taut: tension at C >= this [N] at every "
           "collocation point; -1 (any negative value): no tension constraint"),
    _other("transcription", _D.transcription, "lgr: LGR collocation with hp refinement (accuracy reference) | zoh: "
           "controls held over each control period as the controller applies them (docs/planner.md)"),
    _int("zoh_substeps", _D.zoh_substeps, 1, 64, "zoh: RK4 steps of the plan's model per control period"),
    _float("trajectory_dt_s", 1.0, 0.0, 60.0, "resampling step of the published trajectory [s] (0: nodes)"),
]
_CONFIG_KEYS = ("model", "cost", "deploy_accel_min", "deploy_accel_max", "thrust_max", "free_tf", "tf_s", "time_weight",
                "deploy_reg_weight", "mesh_intervals", "mesh_degree", "degree_max", "mesh_tolerance",
                "max_refinements", "max_wall_time_s", "transcription", "zoh_substeps")

# periodic replanning (receding horizon, tsr_planner.receding): declared with the rest, not part of PlannerConfig
RECEDING_PARAMETERS = [
    _float("replan_period_s", 0.0, 0.0, 5000.0, "replan every this many seconds of simulated time from the latest "
           "/tsr/state, to the same capture time (0: off)"),
    _float("replan_latency_s", 0.0, 0.0, 5000.0, "a replan triggered at t applies from t + this (compute delay; must "
           "be < replan_period_s) [s]"),
    _float("replan_min_horizon_s", receding.DEFAULT_MIN_HORIZON_S, 1e-3, 5000.0, "no replan whose remaining horizon "
           "t_f - (t + latency) is below this; replanning ends at the first such trigger [s]"),
    _int("replan_fail_index", 0, 0, 1000000, "fault injection: the k-th periodic replan fails without solving "
         "(0: none)"),
    _float("replan_delay_s", 0.0, 0.0, 3600.0, "fault injection: wall time added to every periodic replan before "
           "it is published [s]"),
]
PARAMETERS.extend(RECEDING_PARAMETERS)


def config_from_values(values: dict) -> PlannerConfig:
    """PlannerConfig from node parameter values; raises PlannerConfigError with the reason."""
    if values.get("scenario", "chapter") != "chapter":
        raise PlannerConfigError(f"scenario={values['scenario']!r}: only 'chapter' is available")
    kwargs = {k: values[k] for k in _CONFIG_KEYS if k in values}
    tension = values.get("min_tether_tension_N", -1.0)
    if tension is not None and not (isinstance(tension, (int, float)) and float(tension) < 0):
        kwargs["min_tether_tension_N"] = tension  # validated by PlannerConfig (non-finite is rejected)
    try:
        kwargs["params"] = model_params(values)
    except ModelError as exc:
        raise PlannerConfigError(str(exc)) from None
    phi = math.radians(float(values.get("phi_max_deg", math.degrees(_D.phi_max))))
    kwargs.update(phi_min=-phi, phi_max=phi)
    if kwargs.get("degree_max", _D.degree_max) < kwargs.get("mesh_degree", _D.mesh_degree):
        raise PlannerConfigError("degree_max must be >= mesh_degree")
    try:
        return PlannerConfig(**kwargs)
    except ModelError as exc:
        raise PlannerConfigError(str(exc)) from None


class PlannerNode(Node):
    def __init__(self, **kwargs):
        super().__init__("planner", **kwargs)
        for name, default, desc in PARAMETERS:
            declare_checked(self, name, default, desc)  # int for float taken; bad values refused by name
        config_from_values(self._values())  # fail early on bad overrides
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self._lock = threading.Lock()
        self._busy = False
        self._last: PlanResult | None = None  # last successful plan
        self._last_start_time = 0.0  # simulated time of its t = 0
        self._state: views.State | None = None
        self._state_error: str | None = None
        group = ReentrantCallbackGroup()
        self._traj_pub = self.create_publisher(JointTrajectory, topics.TRAJECTORY, topics.TRAJECTORY_QOS)
        self._status_pub = self.create_publisher(DiagnosticArray, topics.PLANNER_STATUS, topics.STATUS_QOS)
        self.create_subscription(JointState, topics.STATE, self._on_state, topics.STATE_QOS)
        self.create_service(Trigger, topics.PLAN_SERVICE, self._on_plan, callback_group=group)
        self.create_service(Trigger, topics.REPLAN_SERVICE, self._on_replan, callback_group=group)
        self._init_receding()
        self.get_logger().info(f"planner ready: {topics.PLAN_SERVICE}, {topics.REPLAN_SERVICE}")

    # --- parameters
    def _values(self, overrides=None) -> dict:
        values = {name: self.get_parameter(name).value for name, _, _ in PARAMETERS}
        values.update(overrides or {})
        return values

    def _on_set_parameters(self, params) -> SetParametersResult:
        try:
            config_from_values(self._values({p.name: p.value for p in params}))
        except (PlannerConfigError, ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=f"rejected: {exc}")
        return SetParametersResult(successful=True)

    # --- inputs
    def _on_state(self, msg: JointState) -> None:
        try:
            self._state, self._state_error = views.State.from_msg(msg), None
        except views.ValidationError as exc:
            self._state_error = str(exc)

    # --- services
    async def _on_plan(self, request, response):
        return await self._serve(response, replan=False)

    async def _on_replan(self, request, response):
        return await self._serve(response, replan=True)

    async def _serve(self, response, replan: bool):
        with self._lock:
            if self._busy:
                response.success, response.message = False, "busy: a plan is being computed"
                return response
            self._busy = True
        try:
            job = self._prepare(replan)
            if isinstance(job, str):
                result, start = None, 0.0
                reason = job
            else:
                future = Future(executor=self.executor)
                wake = self.executor.create_task if self.executor is not None else None

                def work():
                    try:
                        out = job["run"]()
                    except Exception as exc:  # report, never kill the node
                        out = exc
                    if wake is not None:
                        wake(lambda: future.set_result(out))  # resolved on the executor thread
                    else:
                        future.set_result(out)

                threading.Thread(target=work, name="planner-solve", daemon=True).start()
                result = await future
                start = job["start_time"]
                reason = f"planner error: {result!r}" if isinstance(result, Exception) else None
                if reason:
                    result = None
            return self._finish(response, result, start, reason, "replan" if replan else "plan")
        finally:
            with self._lock:
                self._busy = False

    def _prepare(self, replan: bool):
        """The solve to run (dict with run() and start_time), or a reason string why not."""
        try:
            cfg = config_from_values(self._values())
        except PlannerConfigError as exc:
            return f"bad parameters: {exc}"
        planner = Planner(cfg)
        if not replan:
            dev = bool(self.get_parameter("initial_deviation").value)
            x0 = scenario.initial_state(deviation=dev)
            return {"run": lambda: planner.plan(x0), "start_time": 0.0}
        if self._state_error is not None:
            return f"latest state on {topics.STATE} is invalid: {self._state_error}"
        if self._state is None:
            return f"no state received on {topics.STATE} yet"
        state = self._state
        last = self._last
        if (last is not None and last.config.model == cfg.model and last.config.free_tf == cfg.free_tf
                and last.config.cost == cfg.cost):
            t_offset = state.t - self._last_start_time
            if not cfg.free_tf and last.tf - t_offset <= 1.0:
                return (f"state time {state.t:.3f} s is at or past the planned capture time "
                        f"{self._last_start_time + last.tf:.3f} s: nothing left to replan")
            return {"run": lambda: planner.replan(state.x, t_offset, last), "start_time": state.t}
        return {"run": lambda: planner.plan(state.x), "start_time": state.t}

    def _finish(self, response, result: PlanResult | None, start: float, reason: str | None, request: str):
        if result is not None and result.ok:
            try:
                dt = float(self.get_parameter("trajectory_dt_s").value)
                traj = result.dense(dt, start_time=start) if dt > 0 else result.trajectory
                traj = views.Trajectory(traj.t, traj.x, traj.u, traj.xdot, traj.info, start)
                msg = traj.to_msg()
            except (views.ValidationError, ValueError, RuntimeError) as exc:
                result, reason = None, f"trajectory could not be published: {exc}"
            else:
                self._traj_pub.publish(msg)
                self._last, self._last_start_time = result, start
                self._receding_capture_ns = receding.trajectory_end_ns(msg)  # capture time of the periodic replans
                summary = result.summary()
                level = views.DIAG_OK if result.mesh_converged else views.DIAG_WARN
                text = "success" + (f" ({result.reason})" if result.reason else "")
                self._publish_status(level, text, summary, request, start)
                response.success = True
                unit = "N^2 s" if result.cost_kind == "energy" else "N s"
                response.message = (f"{request}: {result.cost_kind} cost {result.cost:.6g} {unit}, tf "
                                    f"{result.tf:.1f} s, {result.iterations} IPOPT iterations, "
                                    f"{result.summary()['mesh_intervals']} intervals, error {result.error_estimate:.2g}, {result.solve_time_s:.3f} s")
                return response
        if result is not None:
            reason = result.reason
            summary = result.summary()
        else:
            summary = {"status": "failure", "reason": reason}
        self._publish_status(views.DIAG_ERROR, f"failure: {reason}", summary, request, start)
        self.get_logger().warning(f"{request} failed: {reason}")
        response.success, response.message = False, f"{request} failed: {reason}"
        return response

    def _publish_status(self, level, message, summary: dict, request: str, start: float):
        values = {k: summary.get(k) for k in ("status", "reason", "cost", "tf", "solve_time_s", "iterations",
                                              "mesh_intervals", "mesh_nodes", "error_estimate", "model",
                                              "ipopt_status", "mesh_converged", "cost_kind", "fuel_Ns")}
        values = {k: ("" if v is None else v) for k, v in values.items()}
        values["request"] = request
        values["start_time"] = start
        status = views.make_diagnostic_status(STATUS_NAME, level, message[:500], values)
        now = self.get_clock().now().nanoseconds * 1e-9
        self._status_pub.publish(views.make_diagnostic_array(now, [status]))

    # --- periodic replanning (receding horizon): the schedule and the tail are tsr_planner.receding's
    def _init_receding(self) -> None:
        self._receding_capture_ns: int | None = None  # end of the last plan published (all versions end there)
        self._schedule = receding.ReplanSchedule(self._receding_config())
        self.replans: list[dict] = []  # outcome of every periodic replan (the status values)
        self.add_on_set_parameters_callback(self._on_set_receding)
        self.create_subscription(JointState, topics.STATE, self._on_state_receding, topics.STATE_QOS)

    def _receding_config(self, overrides=None) -> receding.ReplanConfig:
        v = {n: self.get_parameter(n).value for n in ("replan_period_s", "replan_latency_s", "replan_min_horizon_s")}
        v.update(overrides or {})  # (only these three: this runs for every state)
        try:
            return receding.ReplanConfig(v["replan_period_s"], v["replan_latency_s"], v["replan_min_horizon_s"])
        except ValueError as exc:
            raise PlannerConfigError(str(exc)) from None

    def _on_set_receding(self, params) -> SetParametersResult:
        try:
            self._receding_config({p.name: p.value for p in params})
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=f"rejected: {exc}")
        return SetParametersResult(successful=True)

    def _on_state_receding(self, msg: JointState) -> None:
        """Plain callback (works on the EventsExecutor too): trigger a periodic replan; the solve runs in a worker
        thread that publishes the version and the status itself."""
        cfg = self._receding_config()
        if not cfg.enabled or self._receding_capture_ns is None:
            return
        if self._schedule.config != cfg:
            self._schedule = receding.ReplanSchedule(cfg)
        trig = self._schedule.on_state(views.stamp_to_nanoseconds(msg.header.stamp), self._receding_capture_ns)
        if trig is None:
            return
        try:
            state = views.State.from_msg(msg)  # parsed only when it triggers a replan
        except views.ValidationError as exc:
            self._receding_status(trig, views.DIAG_ERROR, "failure", f"invalid state: {exc}", {})
            return
        if not trig.due:
            self._receding_status(trig, views.DIAG_OK, "stopped", f"replanning ended: remaining horizon "
                                  f"{trig.horizon_s:.3f} s < replan_min_horizon_s {cfg.min_horizon_s:g} s", {})
            return
        with self._lock:
            busy, self._busy = self._busy, True
        if busy:
            self._receding_status(trig, views.DIAG_ERROR, "failure", "busy: a plan is being computed", {})
            return
        threading.Thread(target=self._run_receding, args=(trig, state, self._receding_capture_ns),
                         name="planner-replan", daemon=True).start()

    def _run_receding(self, trig: receding.Trigger, state: views.State, capture_ns: int) -> None:
        t0 = time.perf_counter()
        extra: dict = {}
        try:
            last, origin = self._last, self._last_start_time
            if int(self.get_parameter("replan_fail_index").value) == trig.index:
                reason = "injected failure (replan_fail_index)"
            elif last is None or not last.ok:
                reason = "no plan to replan from"
            else:
                cfg = config_from_values(self._values())
                x0, projected = receding.initial_state(cfg, state.x)
                result = Planner(cfg).replan(x0, state.t - origin, last)
                summary = result.summary()
                extra = {k: summary.get(k) for k in ("cost", "iterations", "mesh_intervals", "error_estimate",
                                                     "mesh_converged", "ipopt_status")}
                extra["initial_state_projected"] = projected
                reason = None if result.ok else result.reason
                if result.ok:
                    dt = float(self.get_parameter("trajectory_dt_s").value)
                    info = {"request": receding.REQUEST, "replan_index": trig.index}
                    msg = receding.tail_trajectory(result, trig.trigger_ns, trig.target_ns, capture_ns, dt,
                                                   info).to_msg()
                    if receding.trajectory_end_ns(msg) != capture_ns:
                        raise RuntimeError("tail does not end at the capture time")
                    time.sleep(float(self.get_parameter("replan_delay_s").value))
                    self._traj_pub.publish(msg)
                    self._last, self._last_start_time = result, state.t
        except Exception as exc:  # report, never kill the node
            reason = f"planner error: {exc!r}"
        finally:
            with self._lock:
                self._busy = False
        extra["solve_time_s"] = time.perf_counter() - t0
        if reason is None:
            level = views.DIAG_OK if extra.get("mesh_converged", True) else views.DIAG_WARN
            self._receding_status(trig, level, "success", "", extra)
        else:
            self.get_logger().warning(f"periodic replan {trig.index} failed: {reason}")
            self._receding_status(trig, views.DIAG_ERROR, "failure", reason, extra)

    def _receding_status(self, trig: receding.Trigger, level: int, status: str, reason: str, extra: dict) -> None:
        values = {"request": receding.REQUEST, "status": status, "reason": reason, "replan_index": trig.index,
                  "trigger_time_ns": trig.trigger_ns, "target_time_ns": trig.target_ns,
                  "trigger_time_s": trig.trigger_ns * 1e-9, "target_time_s": trig.target_ns * 1e-9,
                  "horizon_s": trig.horizon_s}
        values.update({k: ("" if v is None else v) for k, v in extra.items()})
        self.replans.append(values)
        text = f"periodic replan {trig.index} for t={trig.target_ns * 1e-9:.3f} s: {status}"
        st = views.make_diagnostic_status(STATUS_NAME, level, (text + (f": {reason}" if reason else ""))[:500], values)
        try:
            self._status_pub.publish(views.make_diagnostic_array(trig.trigger_ns * 1e-9, [st]))
        except Exception as exc:  # the node is shutting down under a late worker: nothing to tell anyone
            self.get_logger().debug(f"status not published: {exc!r}")


def main(args=None) -> int:
    from tsr_msgs_py.node_main import spin_node

    return spin_node(PlannerNode, "planner_node", (PlannerConfigError,), args)


if __name__ == "__main__":
    raise SystemExit(main())
