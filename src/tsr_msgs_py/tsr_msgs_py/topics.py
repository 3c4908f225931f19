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

# Lockstep streams: reliable, keep a few, volatile.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
COMMAND_QOS = STATE_QOS
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Latched: late joiners get the last message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
TRAJECTORY_QOS = LATCHED_QOS
STATUS_QOS = LATCHED_QOS
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
VIS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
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
