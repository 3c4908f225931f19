# Controller node parameters (installed to share/tsr_controller/config/controller.yaml). Use with
#   ros2 run tsr_controller controller_node --ros-args --params-file <prefix>/share/tsr_controller/config/controller.yaml
/**:
  ros__parameters:
    # physical parameters (m_B, I_B, mu, d, d_M, orbit_altitude_m, tether_EA_N, tether_damping_s):
    # share/tsr_plant/config/physical.yaml, one file for every node (--params-file it too)
    approach: chapter             # chapter (tracks /tsr/trajectory) | tether-aware | free-flyer (own guidance)
    approach_tf_s: 230.0          # capture time t_f of the tether-aware / free-flyer guidance [s]
    mode: coordinated             # coordinated (attitude decoupling) | traditional (separate loops)
    gain_schedule: scheduled      # scheduled (theta gains x m* l) | constant (the chapter's)
    k_pl: 0.25                    # tether length P gain [1/s^2]
    k_dl: 1.0                     # tether length D gain [1/s]
    k_pth_scheduled: 0.04         # omega_theta^2 [1/s^2] (omega_theta = 0.2 rad/s)
    k_dth_scheduled: 0.4          # 2 zeta omega_theta [1/s] (zeta = 1)
    k_pth_constant: 20.0          # [N/rad]
    k_dth_constant: 35.0          # [N s/rad]
    k_pph: 1.4                    # attitude P gain [N/rad]
    k_dph: 2.8                    # attitude D gain [N s/rad]
    deploy_accel_min: -0.2        # saturation [m/s^2]
    deploy_accel_max: 0.1
    thrust_max: 0.2               # saturation |F| [N]
    control_period_s: 0.1         # the command is held this long; u* taken at mid-period
    safe_deploy_accel: 0.0        # safe command: zero thrust, this deploy acceleration (0: constant rate)
    stale_timeout_s: 2.0          # wall time without a state before "stale"
    diagnostics_period_s: 5.0     # simulated time between diagnostics
    replan_period_s: 0.0          # periodic replanning (docs/replanning.md), as the planner's; 0: off
    replan_latency_s: 0.0         # a replan triggered at t applies from t + this [s]
    replan_min_horizon_s: 20.0    # replanning ends when t_f - (t + latency) is below this [s]
    replan_wait_s: 60.0           # wall time to defer the answer at a version's start, then "late replan"
