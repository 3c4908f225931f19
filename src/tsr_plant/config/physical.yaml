# The physical parameters, one source for every node (plant, planner, controller): node name /**.
#   ros2 run tsr_plant plant_node --ros-args --params-file <prefix>/share/tsr_plant/config/physical.yaml
# (the same file for planner_node and controller_node). Chapter section 5.3 values, SI units.
/**:
  ros__parameters:
    m_B: 2.0                      # robot mass [kg]
    I_B: 0.1                      # robot inertia about y_B [kg m^2]
    mu: 0.0045                    # tether line density [kg/m]
    d: 0.3                        # |CB| [m]
    d_M: 0.2                      # attitude thruster arm [m]
    orbit_altitude_m: 500000.0    # circular orbit; omega = sqrt(GM / (R_E + h)^3)
    tether_EA_N: 312500.0         # beads plant: E A of a Kevlar line of 4.5 g/m (E 100 GPa, rho 1440 kg/m^3)
    tether_damping_s: 0.01        # beads plant: Kelvin-Voigt alpha [s]
