# tsr-campaign: a capture envelope over the tether line density mu (a sweep with Monte Carlo at each point).
#   tsr-campaign run $(python -c "import ament_index_python as a; print(a.get_package_share_directory('tsr_sil'))")/config/sweep_mu.yaml
#   tsr-campaign report build/campaign/sweep_mu/results.parquet     (envelope.png: capture rate with its interval vs mu)
# The planner and the controller keep the nominal mu = 0.0045 kg/m; the plant flies each swept value. Run ids:
# point p, run k -> id p * runs + k; run k draws the same dispersed values at every point (common random numbers),
# so the points differ by mu alone.
name: sweep_mu
scenario: chapter
deviation: true
runs: 50                   # Monte Carlo runs per sweep point (4 points: 200 runs)
seed: 20261220
capture_tolerance_m: 0.5
sweep:
  mu: [0.003, 0.0045, 0.007, 0.01]   # [kg/m] line density: 0.67x to 2.2x the nominal
dispersions:
  l0:         {dist: normal, mean: 1.0, std: 0.02}
  l_dot0:     {dist: normal, mean: 10.0, std: 0.1}
  theta0:     {dist: normal, mean: 0.0, std: 0.0175}
  theta_dot0: {dist: normal, mean: 0.0, std: 0.002}
  phi0:       {dist: normal, mean: 0.0, std: 0.0175}
  phi_dot0:   {dist: normal, mean: 0.0, std: 0.005}
  m_B:        {dist: normal, mean: 2.0, std: 0.04}
  I_B:        {dist: normal, mean: 0.1, std: 0.005}
  thrust_scale_F_Bx: {dist: truncnormal, mean: 1.0, std: 0.03, low: 0.9, high: 1.1}
  thrust_scale_F_Bz: {dist: truncnormal, mean: 1.0, std: 0.03, low: 0.9, high: 1.1}
  thrust_scale_F_M:  {dist: truncnormal, mean: 1.0, std: 0.03, low: 0.9, high: 1.1}
  deploy_accel_scale: {dist: lognormal, median: 1.0, sigma: 0.02}
  sensor_noise_theta: {dist: uniform, low: 0.0, high: 2.0e-5}
  sensor_noise_phi:   {dist: uniform, low: 0.0, high: 5.0e-4}
correlations:
  - names: [m_B, I_B]        # a heavier robot is also a larger one: mass and inertia correlated
    matrix: [[1.0, 0.8], [0.8, 1.0]]
