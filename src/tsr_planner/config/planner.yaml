# Parameters of the tsr_planner node "planner" (installed to share/tsr_planner/config/planner.yaml).
# Run: planner_node --ros-args --params-file share/tsr_planner/config/planner.yaml
planner:
  ros__parameters:
    # physical parameters (m_B, I_B, mu, d, d_M, orbit_altitude_m, tether_EA_N, tether_damping_s):
    # share/tsr_plant/config/physical.yaml, one file for every node (--params-file it too)
    scenario: chapter            # boundary conditions of section 5.3
    model: coupled               # coupled | chapter | rod
    cost: energy                 # energy (int 1/2 sum F^2 dt, eq. 5.31) | fuel (int sum |F| dt; docs/planner.md)
    initial_deviation: false     # plan from the chapter's deviated state (l0 + 0.1 m, theta0 + 5 deg)
    deploy_accel_min: -0.2       # m/s^2, planning limits of section 5.3
    deploy_accel_max: -0.02      # m/s^2
    thrust_max: 0.15             # N, |F_Bx|, |F_Bz|, |F_M|
    phi_max_deg: 1.0             # deg, |phi| bound
    free_tf: false               # fixed tf (see README "Final time")
    tf_s: 230.0                  # s
    time_weight: 0.05            # N^2, cost per second when free_tf
    deploy_reg_weight: 0.1       # eps of eps * int l_ddot0^2 dt (README "Regularization")
    mesh_intervals: 12
    mesh_degree: 5
    degree_max: 10
    mesh_tolerance: 1.0e-5       # max relative state error per interval
    max_refinements: 10          # cost: fuel needs ~20 (and max_wall_time_s ~120)
    max_wall_time_s: 20.0        # s per solve; cost: fuel needs more (~120 s, docs/planner.md)
    min_tether_tension_N: -1.0   # N, tension at C >= this at every collocation point; -1: off (README "Tether tension")
    transcription: lgr           # lgr (LGR collocation, hp refinement) | zoh (controls held per 0.1 s period; docs/planner.md)
    zoh_substeps: 2              # zoh: RK4 steps per control period
    trajectory_dt_s: 1.0         # published trajectory resampled every 1 s (plus mesh boundaries)
    # periodic replanning (receding horizon, docs/replanning.md)
    replan_period_s: 0.0         # s of simulated time between replans; 0: off
    replan_latency_s: 0.0        # s, a replan triggered at t applies from t + this (< replan_period_s)
    replan_min_horizon_s: 20.0   # s, no replan with t_f - (t + latency) below this; replanning ends there
    replan_fail_index: 0         # fault injection: the k-th periodic replan fails (0: none)
    replan_delay_s: 0.0          # fault injection: wall time added to every periodic replan before publishing
