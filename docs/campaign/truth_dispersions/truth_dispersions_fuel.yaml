# = src/tsr_sil/config/truth_dispersions.yaml with approach: tether-aware-fuel (docs/approach.md section 13)
# The tether-aware approach (issue 15, docs/approach.md sections 8-9) on the truth plant (beads), with the
# line-force estimator in the loop: Monte Carlo over the robot's and the line's physics, the sensors and the
# actuators. The controller and the estimator keep the nominal model (they never see these values); the approach
# plans its own guidance from the nominal start (no chapter plan). Run by bench/approach_campaign.py (this build's
# tsr-campaign flies only the chapter approach). Faults are drawn in 9 % of the runs and reported separately.
# Units SI (m, s, rad, kg, N). Ranges: chapter_dispersions.yaml's 1-sigma values where they exist; the line's EA
# and alpha as in docs/truth_plant.md (Kevlar, EA 3.1e5 N, alpha 0.01 s); the navigation sensor about the typical
# figures of docs/estimation.md (0.03 m, 3 mm/s, 5e-4 rad, 1e-4 rad/s; deployer 1 cm, 2 mm/s, 5 mN).
name: truth_dispersions
scenario: chapter
approach: tether-aware-fuel     # tether-aware | tether-aware-loadcell (idealization) | free-flyer | chapter
deviation: true              # the chapter's initial deviations (+0.1 m, +5 deg) on top of the dispersed release
runs: 200
seed: 20261220
capture_tolerance_m: 0.5     # captured: C within this of the capture point at t_f AND at t_f + 20 s
plant:
  model: beads
  rate_hz: 10
  params: {n_beads: 20}
planner:
  tf_s: 230.0                # the approach's t_f (its own guidance; the run ends at t_f + 20 s)
dispersions:
  # --- release state (deployer ejection) ---------------------------------------------------------------
  l0:         {dist: normal, mean: 1.0, std: 0.02}
  l_dot0:     {dist: normal, mean: 10.0, std: 0.1}
  theta0:     {dist: normal, mean: 0.0, std: 0.0175}
  theta_dot0: {dist: normal, mean: 0.0, std: 0.002}
  phi0:       {dist: normal, mean: 0.0, std: 0.0175}
  phi_dot0:   {dist: normal, mean: 0.0, std: 0.005}
  # --- mass properties and the line -------------------------------------------------------------------
  m_B:        {dist: normal, mean: 2.0, std: 0.04}         # [kg] 2 %
  I_B:        {dist: normal, mean: 0.1, std: 0.005}        # [kg m^2] 5 %
  mu:         {dist: normal, mean: 0.0045, std: 0.000225}  # [kg/m] 5 %
  d:          {dist: normal, mean: 0.3, std: 0.003}        # [m] 1 %
  EA:         {dist: uniform, low: 1.0e5, high: 6.0e5}     # [N] axial stiffness, x0.3 to x2 of the Kevlar line
  alpha:      {dist: uniform, low: 0.002, high: 0.05}      # [s] Kelvin-Voigt damping
  # --- actuators ----------------------------------------------------------------------------------------
  thrust_scale_F_Bx: {dist: normal, mean: 1.0, std: 0.03}
  thrust_scale_F_Bz: {dist: normal, mean: 1.0, std: 0.03}
  thrust_scale_F_M:  {dist: normal, mean: 1.0, std: 0.03}
  misalignment_F_Bx: {dist: normal, mean: 0.0, std: 0.0087}
  misalignment_F_Bz: {dist: normal, mean: 0.0, std: 0.0087}
  deploy_accel_scale: {dist: normal, mean: 1.0, std: 0.02}
  deploy_accel_bias:  {dist: normal, mean: 0.0, std: 0.001}
  command_drop:       {dist: uniform, low: 0.0, high: 0.05}
  # --- relative-navigation and deployer sensor (what the approach reads) -----------------------------------
  nav_noise_x_C:     {dist: uniform, low: 0.0, high: 0.03}
  nav_noise_z_C:     {dist: uniform, low: 0.0, high: 0.03}
  nav_noise_vx_C:    {dist: uniform, low: 0.0, high: 0.003}
  nav_noise_vz_C:    {dist: uniform, low: 0.0, high: 0.003}
  nav_noise_phi:     {dist: uniform, low: 0.0, high: 5.0e-4}
  nav_noise_phi_dot: {dist: uniform, low: 0.0, high: 1.0e-4}
  nav_bias_x_C:      {dist: normal, mean: 0.0, std: 0.01}     # [m]
  nav_bias_z_C:      {dist: normal, mean: 0.0, std: 0.01}
  nav_bias_phi:      {dist: normal, mean: 0.0, std: 5.0e-4}   # [rad]
  nav_latency:       {dist: choice, values: [0, 1, 2], weights: [0.5, 0.3, 0.2]}
  deployer_noise_l0:        {dist: uniform, low: 0.0, high: 0.01}
  deployer_noise_l0_dot:    {dist: uniform, low: 0.0, high: 0.002}
  deployer_noise_tension_P: {dist: uniform, low: 0.0, high: 0.005}
  # --- faults (reported separately) -------------------------------------------------------------------------
  fault_thruster:   {dist: choice, values: [none, F_Bx, F_Bz, F_M], weights: [0.91, 0.03, 0.03, 0.03]}
  fault_mode:       scale
  fault_value:      {dist: uniform, low: 0.0, high: 0.5}
  fault_start_s:    {dist: uniform, low: 0.0, high: 230.0}
  fault_duration_s: {dist: uniform, low: 1.0, high: 60.0}
