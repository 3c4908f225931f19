# tsr-campaign: Monte Carlo dispersions around the chapter's closed-loop case (E2, Fig. 5.6).
#   tsr-campaign $(python -c "import ament_index_python as a; print(a.get_package_share_directory('tsr_sil'))")/config/chapter_dispersions.yaml
# Distributions: {dist: normal, mean, std} | {dist: uniform, low, high} | {dist: fixed, value} (or a bare value) |
# {dist: choice, values: [...], weights: [...]}. Units SI (m, s, rad, kg, N). A normal must keep mean +- 5 std
# inside the quantity's domain. Ranges below: 1-sigma values of a small robot (2 kg) on a deployer, documented in
# docs/campaign.md ("The shipped campaign"); the controller keeps the nominal model (it never sees dispersions),
# the planner plans once on the nominal configuration.
name: chapter_dispersions
scenario: chapter
deviation: true            # the chapter's initial deviations (+0.1 m, +5 deg) on top of the dispersed initial state
runs: 1000
seed: 20261214
capture_tolerance_m: 0.5   # success: final distance of C to the capture point <= this
plant:
  model: coupled           # coupled (the planner's model) | beads (the lumped-mass truth plant, where built)
  rate_hz: 10
planner:
  model: coupled           # tf_s: null (230 s), min_tension_N: null (no tension floor), as the chapter
controller:
  kind: coordinated
  schedule: scheduled
dispersions:
  # --- release state (deployer ejection) ---------------------------------------------------------------
  l0:         {dist: normal, mean: 1.0, std: 0.02}      # [m] length at release, 2 cm
  l_dot0:     {dist: normal, mean: 10.0, std: 0.1}      # [m/s] ejection speed, 1 %
  theta0:     {dist: normal, mean: 0.0, std: 0.0175}    # [rad] 1 deg, on top of the +5 deg deviation
  theta_dot0: {dist: normal, mean: 0.0, std: 0.002}     # [rad/s] tip-off of the tether line, 0.11 deg/s
  phi0:       {dist: normal, mean: 0.0, std: 0.0175}    # [rad] attitude at release, 1 deg
  phi_dot0:   {dist: normal, mean: 0.0, std: 0.005}     # [rad/s] attitude tip-off rate, 0.29 deg/s
  # --- mass properties of the plant (the controller keeps the nominal 2 kg, 0.0045 kg/m, 0.3 m) ------------
  m_B:        {dist: normal, mean: 2.0, std: 0.04}      # [kg] 2 % (propellant load, margins)
  I_B:        {dist: normal, mean: 0.1, std: 0.005}     # [kg m^2] 5 %
  mu:         {dist: normal, mean: 0.0045, std: 0.000225}  # [kg/m] line density, 5 %
  d:          {dist: normal, mean: 0.3, std: 0.003}     # [m] attachment-to-centre of mass |CB|, 1 %
  # --- actuators ------------------------------------------------------------------------------------------
  thrust_scale_F_Bx: {dist: normal, mean: 1.0, std: 0.03}   # cold-gas thrust magnitude, 3 % (1 sigma)
  thrust_scale_F_Bz: {dist: normal, mean: 1.0, std: 0.03}
  thrust_scale_F_M:  {dist: normal, mean: 1.0, std: 0.03}
  misalignment_F_Bx: {dist: normal, mean: 0.0, std: 0.0087} # [rad] thrust direction, 0.5 deg
  misalignment_F_Bz: {dist: normal, mean: 0.0, std: 0.0087}
  deploy_accel_scale: {dist: normal, mean: 1.0, std: 0.02}  # deployer brake, 2 %
  deploy_accel_bias:  {dist: normal, mean: 0.0, std: 0.001} # [m/s^2] deployer friction offset, 1 mm/s^2
  # --- sensors (relative navigation output seen by the controller: white noise per sample, bias, delay) --
  sensor_noise_l:         {dist: uniform, low: 0.0, high: 0.01}     # [m] reel encoder / ranging, <= 1 cm
  sensor_noise_l_dot:     {dist: uniform, low: 0.0, high: 0.002}    # [m/s]
  sensor_noise_theta:     {dist: uniform, low: 0.0, high: 2.0e-5}   # [rad] line of sight, 2.8 cm at 1.4 km
  sensor_noise_theta_dot: {dist: uniform, low: 0.0, high: 2.0e-6}   # [rad/s] (the scheduled D gain is ~2300 N s/rad at 1.4 km)
  sensor_noise_phi:       {dist: uniform, low: 0.0, high: 5.0e-4}   # [rad] attitude, 0.03 deg
  sensor_noise_phi_dot:   {dist: uniform, low: 0.0, high: 1.0e-4}   # [rad/s] gyro
  sensor_bias_theta:      {dist: normal, mean: 0.0, std: 1.0e-5}    # [rad] line-of-sight bias, 1.4 cm at 1.4 km
  sensor_bias_phi:        {dist: normal, mean: 0.0, std: 5.0e-4}    # [rad] attitude bias
  sensor_latency:         {dist: choice, values: [0, 1, 2], weights: [0.5, 0.3, 0.2]}  # [control periods]
  # --- faults ---------------------------------------------------------------------------------------------
  fault_thruster:   {dist: choice, values: [none, F_Bx, F_Bz, F_M], weights: [0.91, 0.03, 0.03, 0.03]}
  fault_mode:       scale                                # the faulty thruster delivers fault_value x its command
  fault_value:      {dist: uniform, low: 0.0, high: 0.5} # degraded to 0-50 % (0: dead)
  fault_start_s:    {dist: uniform, low: 0.0, high: 230.0}
  fault_duration_s: {dist: uniform, low: 1.0, high: 60.0}
  command_drop:     {dist: uniform, low: 0.0, high: 0.05}  # up to 5 % of the commands lost (the plant holds the last)
