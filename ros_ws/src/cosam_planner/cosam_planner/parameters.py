"""The planner node's parameters, each declared once with its type, default, description
and range (`cosam_ros.parameters`); `config/planner.yaml` sets them."""

from cosam_ros import topics
from cosam_ros.parameters import ParameterSpec

PARAMETERS = [
    ParameterSpec(
        'scene',
        'scene',
        'scene MJCF of cosam_description whose static obstacles the plans avoid (without .xml)',
        choices=('scene', 'scene_obstacle'),
    ),
    ParameterSpec('control_period', 0.002, 'T0, the sampling period of the paths [s]', 1e-4, 0.1),
    ParameterSpec(
        'collision_clearance',
        0.002,
        'least distance between hand, object and obstacles [m]',
        0.0,
        0.05,
    ),
    ParameterSpec(
        'closure_tolerance', 1e-5, 'accepted position residual of closure (8) [m]', 1e-9, 0.01
    ),
    ParameterSpec(
        'max_contact_latitude', 1.0, 'largest |latitude| of a contact on the ball [rad]', 0.05, 1.5
    ),
    ParameterSpec(
        'max_tip_contact_angle',
        2.4,
        'largest angle of a contact on the tip from the distal link axis [rad]',
        0.1,
        3.1,
    ),
    ParameterSpec('max_linear_speed', 0.01, 'object speed limit [m/s]', 1e-4, 1.0),
    ParameterSpec('max_angular_speed', 0.1, 'object angular speed limit [rad/s]', 1e-3, 10.0),
    ParameterSpec(
        'max_contact_speed',
        0.06,
        'speed limit of each contact coordinate on the ball [rad/s]',
        1e-3,
        10.0,
    ),
    ParameterSpec(
        'joint_speed_fraction',
        0.5,
        'share of the joint speed limits a path may use [-]',
        0.01,
        1.0,
    ),
    ParameterSpec('acceleration_time', 1.0, 'time from rest to full speed [s]', 0.0, 60.0),
    ParameterSpec(
        'position_resolution',
        0.002,
        'largest object step between checked configurations [m]',
        1e-4,
        0.05,
    ),
    ParameterSpec(
        'rotation_resolution',
        0.02,
        'largest rotation step between checked configurations [rad]',
        1e-3,
        0.5,
    ),
    ParameterSpec(
        'contact_resolution',
        0.02,
        'largest contact step between checked configurations [rad]',
        1e-3,
        0.5,
    ),
    ParameterSpec(
        'planning_time_budget',
        60.0,
        'wall-time safety cap of a plan: reaching it '
        'aborts the goal as unreachable (the iteration budgets end the search) [s]',
        0.1,
        600.0,
    ),
    ParameterSpec(
        'max_iterations',
        5000,
        'RRT iterations of a plan, its search budget (a plan is deterministic for a seed)',
        1,
        1000000,
    ),
    ParameterSpec('shortcut_iterations', 40, 'random shortcut attempts', 0, 10000),
    ParameterSpec(
        'workspace_min',
        [-0.07, -0.07, 0.07],
        'lower corner of the object-centre box [m], world',
        -1.0,
        1.0,
        length=3,
    ),
    ParameterSpec(
        'workspace_max',
        [0.07, 0.07, 0.23],
        'upper corner of the object-centre box [m], world',
        -1.0,
        1.0,
        length=3,
    ),
    ParameterSpec(
        'sampling_margin',
        0.03,
        'RRT samples within this distance of the straight path [m]',
        0.0,
        0.5,
    ),
    ParameterSpec(
        'ik_stride', 20, 'IK at every n-th sample of a path (interpolated between)', 1, 1000
    ),
    ParameterSpec(
        'verify_stride', 4, 'closure (8) checked on every n-th sample of a path', 1, 1000
    ),
    ParameterSpec('seed', 0, 'seed of the RRT', 0, 2**31 - 1),
    ParameterSpec(
        'start_lead', 0.1, 'from publishing a path to its first sample [s, sim time]', 0.0, 10.0
    ),
    ParameterSpec(
        'status_timeout',
        5.0,
        "after the end of a path, wait this long for the controller's final status [s, sim time]",
        0.1,
        3600.0,
    ),
    ParameterSpec(
        'object_pose_source',
        'estimate',
        "the start pose's object pose: estimate (/object/pose_estimate, the controller's "
        'object state estimate) or camera (/object/pose)',
        choices=topics.OBJECT_POSE_SOURCES,
    ),
    ParameterSpec(
        'pose_average_window',
        0.05,
        'the start pose of a plan is the mean of the '
        'camera frames of this long before the newest (vision noise averaged out; a '
        'moving object lags by half of it) [s, stamps]',
        0.0,
        10.0,
    ),
    ParameterSpec(
        'measurement_timeout',
        10.0,
        'a goal waits this long for a measured configuration before it is aborted [s, wall]',
        0.0,
        3600.0,
    ),
    ParameterSpec(
        'pose_window_timeout',
        1.0,
        'a measurement waits at most this long for camera '
        'frames spanning pose_average_window (the sensors are subscribed only to '
        'measure), then averages the frames that came [s, wall]',
        0.0,
        60.0,
    ),
    ParameterSpec(
        'feedback_period',
        0.1,
        "while a goal runs, it reads the controller's statuses "
        'this often (all of them: a final one is never missed) and relays the newest '
        'as feedback [s, wall]',
        0.005,
        10.0,
    ),
    ParameterSpec(
        'controller_silence_timeout',
        10.0,
        'while a path runs, no status at all from '
        'the controller for this long means a node stopped answering: hold and abort '
        '[s, wall]',
        0.5,
        3600.0,
    ),
    ParameterSpec(
        'replan_check_stride', 10, 'when obstacles change, check every n-th sample ahead', 1, 1000
    ),
    ParameterSpec(
        'contacts_free',
        False,
        'paths let the contact motion generator move the contacts (else it follows the planned η)',
    ),
]
