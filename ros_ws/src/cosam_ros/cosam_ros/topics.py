"""Every topic, service and action name of the CoSAM² graph, with its named QoS profile.

One place, so publishers and subscribers cannot drift apart (remap at launch as usual).
Sensor data and commands are published reliable (a consumer may subscribe best effort, which
is compatible); the planned path is latched: transient local, depth 1 (REP 2003 style).
Publishers keep the last 100 samples (0.2 s at T0 = 2 ms), so that a recorder or monitor that
falls behind for a moment still gets every sample of a lockstep run.
"""

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)

WORLD_FRAME = 'world'  # the palm frame: z up, palm plane z = 0 (REP 103)
OBJECT_FRAME = 'ball'  # body frame of the grasped object

# Simulator (or a real hand's drivers).
CLOCK = '/clock'
JOINT_STATES = '/hand/joint_states'
JOINT_COMMANDS = '/hand/joint_commands'
CONTACTS = '/hand/contacts'
OBJECT_POSE = '/object/pose'
# The object state estimate g_po^m(k) (PoseWithCovarianceStamped, frame world, covariance in
# world axes), published by object_motion_generator every sample it computes, SENSOR_QOS.
OBJECT_POSE_ESTIMATE = '/object/pose_estimate'
# Where the controller and the planner take the object pose from (their object_pose_source).
OBJECT_POSE_SOURCES = ('estimate', 'camera')
GROUND_TRUTH_OBJECT_POSE = '/sim/ground_truth/object_pose'
GROUND_TRUTH_CONTACTS = '/sim/ground_truth/contacts'
RESET_GRASP = '/sim/reset_grasp'
# The simulator's statuses, latched (diagnostic_msgs/DiagnosticArray): the lockstep's and the
# real-time loop's, written and read by cosam_sim.diagnostics.
DIAGNOSTICS = '/diagnostics'

# Controller blocks (paper §4, figure 5).
OBJECT_TWIST = '/cosam/object_twist'
CONTACT_VELOCITIES = '/cosam/contact_velocities'
GRASP_FORCES = '/cosam/grasp_forces'
STATUS = '/cosam/status'

# Every node: the shared model it runs with (latched; cosam_ros.model).
MODEL = '/cosam/model'

# Planner (paper §3).
PATH = '/cosam/path'
GOAL_POSE = '/cosam/goal_pose'
OBSTACLES = '/cosam/obstacles'
MANIPULATE_ACTION = '/cosam/manipulate'

# Viewers (cosam_viz): the 3D scene as markers, frame world.
SCENE = '/cosam/scene'


def _reliable(depth: int, latched: bool = False) -> QoSProfile:
    """Reliable, keep the last `depth` samples; transient local when `latched`."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


SENSOR_QOS = _reliable(100)
COMMAND_QOS = _reliable(100)
CLOCK_QOS = _reliable(10)
LATCHED_QOS = _reliable(1, latched=True)
# A subscriber of a latched topic with many publishers (/cosam/model): the last sample of each.
LATCHED_MANY_QOS = _reliable(32, latched=True)
# The joint states and contacts of the node that chooses which sample is computed (the
# composed controller, object_motion_generator with the estimator) and the simulator's commands:
# reliable, the newest sample only. In real time a node that falls behind works on the newest
# sample, not on a backlog that adds its age to the command; in lockstep the simulator
# publishes sample k + 1 only after the command of k, which needed both of k.
NEWEST_INPUT_QOS = _reliable(1)
# The other per-sample inputs (camera frames; the nodes that follow the estimate or the upstream
# outputs of sample k): the last 5 samples, so that the sensors of the chosen k are still there.
INPUT_QOS = _reliable(5)
SENSOR_DATA_QOS = qos_profile_sensor_data  # best effort, for consumers that prefer it
# The scene's MarkerArray (cosam_viz): latched, depth 1, so that a viewer that matches late
# still gets the newest array (at the node's start, the DELETEALL).
SCENE_QOS = _reliable(1, latched=True)
