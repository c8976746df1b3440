# Parameters of the four CoSAM2 controller nodes (descriptions and ranges: PARAMETERS in each
# node's module and COMMON_PARAMETERS in cosam_controller/node_base.py). SI units, radians.
# The object and the grasp limits are not here: they are the shared model (model_file).
/**:
  ros__parameters:
    use_sim_time: true
    control_period: 0.002        # T0 [s]
    model_file: ''               # the shared model (object, grasp limits); '': the default
    lock_spin_joints: false
    vision_period: 0.002         # camera frame period [s]
    vision_latency: 0.0          # [s]
    vision_filter_time_constant: 0.0  # τ of the camera-pose low-pass [s]; 0: none (camera source)
    object_pose_source: estimate # g_po^m(k): estimate (contacts, odometry, camera) | camera
    vision_position_sigma: 0.002     # camera σ as the estimator weighs it [m]
    vision_orientation_sigma: 0.0175 # [rad]

object_motion_generator:
  ros__parameters:
    time_constant: 0.1           # T_c of eq. (12) [s]
    max_linear_speed: 0.05       # [m/s]
    max_angular_speed: 1.0       # [rad/s]

contact_motion_generator:
  ros__parameters:
    time_constant: 0.5           # T_c of eq. (13) [s]
    max_contact_rate: 0.06       # [rad/s]
    quality_gain: 2.0
    latitude_limit: 0.35         # [rad]
    joint_limit_margin: 0.05     # [rad]
    control_latitude: false
    baseline: false

grasp_force_optimizer:
  ros__parameters:
    objective: min_force         # min_force | max_margin
    slip_guard: true             # squeeze a contact measured near its cone harder
    solver: daqp-direct          # DAQP through its own API (fastest always-right; see docs/benchmarks.md)

compliant_motion_control:
  ros__parameters:
    compliance_normal: 0.02      # K_c normal [m/(N s)]
    compliance_tangential: 0.0   # K_c tangential [m/(N s)]
    max_compliance_speed: 0.02   # [m/s]
    damping: 0.0001              # [m]
    baseline: false
    fault_samples: 25
    success_position_tolerance: 0.001     # [m]
    success_orientation_tolerance: 0.0175  # [rad]
