"""Topic and service names and QoS profiles of the TSR graph, in one place."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

STATE = "/tsr/state"  # sensor_msgs/JointState, see views.State
COMMAND = "/tsr/command"  # sensor_msgs/JointState, see views.Command
APPLIED_COMMAND = "/tsr/plant/applied_command"  # sensor_msgs/JointState: the saturated input the plant applied
TRAJECTORY = "/tsr/trajectory"  # trajectory_msgs/JointTrajectory, latched
PLANNER_STATUS = "/tsr/planner/status"  # diagnostic_msgs/DiagnosticArray, latched: last plan's metadata
PLANT_STATUS = "/tsr/plant/status"  # diagnostic_msgs/DiagnosticArray, latched: run state / terminal status
ROBOT_POSE = "/tsr/robot_pose"  # geometry_msgs/PoseStamped of B in the orbital frame
TETHER_MARKER = "/tsr/tether_marker"  # visualization_msgs/Marker line strip P-C-B
CLOCK = "/clock"  # rosgraph_msgs/Clock, published by the plant
DIAGNOSTICS = "/diagnostics"  # diagnostic_msgs/DiagnosticArray

PLAN_SERVICE = "/tsr/planner/plan"  # std_srvs/Trigger: plan from the scenario's initial state
REPLAN_SERVICE = "/tsr/planner/replan"  # std_srvs/Trigger: replan from the latest state, warm-started
PLANT_START_SERVICE = "/tsr/plant/start"  # std_srvs/Trigger: start stepping (when autostart is false)

# Lockstep streams and /clock: reliable, a deep keep-last history on the publisher.
# State and command are transient-local: discovery is per pair of processes, so under load the plant's state
# writer (or the controller's command writer) may match its reader only after the first sample was written;
# a volatile writer then never delivers it and the lockstep waits forever (it used to time out and step on a
# held command, a result that depended on the load). Transient-local delivers that history once matched.
# A reliable writer drops a sample a slow reader has not acknowledged once `depth` newer ones are written, so the
# depth is how far any reader (the recorder above all) may fall behind without loss: with the old depth 10 a
# standalone recorder stopped for 1 s lost ~1,500 states. 5000 is Fast DDS's default max_samples, which also
# caps every reader's queue (keep-all or keep-last >= 5000 alike), so a deeper writer would not help a reader.
# Not KEEP_ALL: on this Fast DDS a keep-all writer with 5000 unacknowledged samples blocks each publish for
# 100 ms (max_blocking_time) and then raises RCLError ("cannot publish data"): a stopped recorder would stall
# and then crash the plant. Lockstep peers never fall more than one message behind, so the depth costs them
# nothing (samples are allocated as needed). Loss beyond it is still detected: see recorder_stats.
LOCKSTEP_DEPTH = 5000
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND_QOS = STATE_QOS
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_DEPTH, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Latched: late joiners get the last message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
TRAJECTORY_QOS = LATCHED_QOS
STATUS_QOS = LATCHED_QOS
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
VIS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# Topic -> (message type string, QoS) for recording and inspection.
TOPIC_TYPES = {
    STATE: ("sensor_msgs/msg/JointState", STATE_QOS),
    COMMAND: ("sensor_msgs/msg/JointState", COMMAND_QOS),
    APPLIED_COMMAND: ("sensor_msgs/msg/JointState", COMMAND_QOS),
    TRAJECTORY: ("trajectory_msgs/msg/JointTrajectory", TRAJECTORY_QOS),
    PLANNER_STATUS: ("diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS),
    PLANT_STATUS: ("diagnostic_msgs/msg/DiagnosticArray", STATUS_QOS),
    ROBOT_POSE: ("geometry_msgs/msg/PoseStamped", VIS_QOS),
    TETHER_MARKER: ("visualization_msgs/msg/Marker", VIS_QOS),
    CLOCK: ("rosgraph_msgs/msg/Clock", CLOCK_QOS),
    DIAGNOSTICS: ("diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTICS_QOS),
}

# Truth plant and sensors (tsr_plant.sensors, tsr_plant.beads): /tsr/state is a measurement.
TRUTH_STATE = "/tsr/truth/state"  # sensor_msgs/JointState, layout as STATE: the plant's true state
DEPLOYER_STATE = "/tsr/deployer/state"  # sensor_msgs/JointState, joint "l0": paid-out length, rate, tension at P
TOPIC_TYPES[TRUTH_STATE] = ("sensor_msgs/msg/JointState", STATE_QOS)
TOPIC_TYPES[DEPLOYER_STATE] = ("sensor_msgs/msg/JointState", STATE_QOS)
# Navigation and estimation (tsr_plant.navigation, tsr_controller.estimator; views in nav_views).
NAV_ODOMETRY = "/tsr/nav/odometry"  # nav_msgs/Odometry: the relative-navigation reading of C, stamped at its sample
ESTIMATE_ODOMETRY = "/tsr/estimator/odometry"  # nav_msgs/Odometry: the estimated C, stamped on the control grid
LINE_FORCE_ESTIMATE = "/tsr/estimator/line_force"  # geometry_msgs/WrenchStamped: estimated line force at C
TOPIC_TYPES[NAV_ODOMETRY] = ("nav_msgs/msg/Odometry", STATE_QOS)
TOPIC_TYPES[ESTIMATE_ODOMETRY] = ("nav_msgs/msg/Odometry", STATE_QOS)
TOPIC_TYPES[LINE_FORCE_ESTIMATE] = ("geometry_msgs/msg/WrenchStamped", STATE_QOS)
# Topics stamped on the control grid t_k = k * period (one message per step): the recorder counts gaps,
# duplicates and backward steps in their stamps (recorder_stats.grid_gaps).
# (Not the readings, /tsr/nav/odometry and /tsr/deployer/state: stamped at their sample time, they repeat the first
# stamp while a sensor latency fills.)
GRID_TOPICS = (STATE, COMMAND, APPLIED_COMMAND, CLOCK, TRUTH_STATE)
