# Parameters of the cosam_planner planner node (descriptions and ranges:
# `cosam_planner/parameters.py`, PARAMETERS). Units: SI, angles in radians.
planner:
  ros__parameters:
    use_sim_time: true
    scene: scene                   # scene MJCF of cosam_description (its static obstacles)
    control_period: 0.002          # T0 [s], as the simulator and controller
    model_file: ''                 # the shared model (object, grasp limits); '': the default
    collision_clearance: 0.002     # [m]
    closure_tolerance: 1.0e-5      # [m]
    max_contact_latitude: 1.0      # [rad]
    max_tip_contact_angle: 2.4     # [rad]
    max_linear_speed: 0.01         # [m/s]
    max_angular_speed: 0.1         # [rad/s]
    max_contact_speed: 0.06        # [rad/s]
    joint_speed_fraction: 0.5      # of the joint speed limits [-]
    acceleration_time: 1.0         # [s]
    position_resolution: 0.002     # [m]
    rotation_resolution: 0.02      # [rad]
    contact_resolution: 0.02       # [rad]
    planning_time_budget: 60.0     # [s, wall] a safety cap: the iteration budgets decide
    max_iterations: 5000
    shortcut_iterations: 40
    workspace_min: [-0.07, -0.07, 0.07]   # [m] (Example 1 moves the ball 60 mm along y)
    workspace_max: [0.07, 0.07, 0.23]     # [m]
    sampling_margin: 0.03          # [m]
    ik_stride: 20
    verify_stride: 4
    seed: 0
    start_lead: 0.1                # [s, sim]
    status_timeout: 5.0            # [s, sim]
    controller_silence_timeout: 10.0  # [s, wall]
    object_pose_source: estimate   # start pose: estimate (/object/pose_estimate) | camera
    pose_average_window: 0.05      # [s] of object poses averaged for a plan's start pose
    measurement_timeout: 10.0      # [s, wall]
    pose_window_timeout: 1.0       # [s, wall] for camera frames spanning the window
    feedback_period: 0.1           # [s, wall] statuses read, newest relayed as feedback
    replan_check_stride: 10
    contacts_free: false
