# Plant node parameters: the chapter's scenario (section 5.3), SI units. Use with
#   ros2 run tsr_plant plant_node --ros-args --params-file <prefix>/share/tsr_plant/config/plant.yaml
/**:
  ros__parameters:
    # physical parameters (m_B, I_B, mu, d, d_M, orbit_altitude_m, tether_EA_N, tether_damping_s):
    # share/tsr_plant/config/physical.yaml, one file for every node (--params-file it too)
    model_variant: coupled        # coupled | chapter | rod | beads (lumped-mass string tether)
    control_period_s: 0.1
    substeps: 10
    integrator: rk4               # rk4 | cvodes
    timing_mode: lockstep         # lockstep | free
    real_time_factor: 1.0         # free mode; 0 = as fast as possible
    hold_command_periods: 10       # lockstep, action hold: hold the last valid command this many missed periods, then thrusters off
    lockstep_timeout_s: 60.0       # lockstep: wall time without the awaited command before the timeout action
    lockstep_timeout_action: fail  # fail: the run ends "stalled" with the reason | hold: fault injection (load-dependent)
    end_time_s: 300.0
    autostart: true
    initial_length_m: 1.0
    initial_deploy_rate_mps: 10.0
    initial_theta_rad: 0.0
    initial_phi_rad: 0.0
    apply_deviation: false        # true: +0.1 m on l and +5 deg on theta
    deviation_length_m: 0.1
    deviation_angle_deg: 5.0
    deploy_accel_min: -0.2
    deploy_accel_max: 0.1
    thrust_max: 0.2
    publish_visualization: true
    visualization_period_s: 0.0     # pose/marker every this many simulated s; 0 = every period
    diagnostics_period_s: 1.0
    publish_navigation: true      # nav + deployer readings every period (false: only while subscribed)
    # lumped-mass tether (model_variant: beads), docs/truth_plant.md
    n_beads: 20                   # beads on the reference length
    tether_reference_length_m: 1414.2   # nominal segment = reference / (n_beads + 1)
    tether_substeps: 20           # IMEX steps per control period
    # sensors (any variant): /tsr/state is a measurement; truth on /tsr/truth/state
    sensor_noise_std: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # l, l_dot, theta, theta_dot, phi, phi_dot (SI)
    sensor_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    sensor_latency_periods: 0     # whole control periods
    sensor_seed: 0
    # relative-navigation and deployer sensor (the tether-aware approach's inputs; seeded by sensor_seed)
    nav_noise_std: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]   # x_C, z_C, vx_C, vz_C, phi, phi_dot (SI)
    nav_bias: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    nav_latency_periods: 0
    deployer_noise_std: [0.0, 0.0, 0.0]             # l0, l0_dot, tension_P (SI)
    deployer_bias: [0.0, 0.0, 0.0]
    deployer_latency_periods: 0
    # actuator errors, faults and command drops (tsr_plant.actuators, docs/campaign.md): nominal
    actuator_thrust_scale: [1.0, 1.0, 1.0]
    actuator_misalignment_rad: [0.0, 0.0]
    deploy_accel_scale: 1.0
    deploy_accel_bias_mps2: 0.0
    fault_thruster: "none"
    fault_mode: "none"
    fault_value: 0.0
    fault_start_s: 0.0
    fault_end_s: 10000000.0
    command_drop_probability: 0.0
    actuator_seed: 0
    initial_theta_rate_radps: 0.0
    initial_phi_rate_radps: 0.0
