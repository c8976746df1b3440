# Parameters of the cosam_sim simulator node (descriptions and ranges: `cosam_sim/simulator_node.py`,
# PARAMETERS). Units: SI, angles in radians.
simulator:
  ros__parameters:
    scene: scene                   # scene MJCF of cosam_description
    clock_mode: lockstep           # realtime | lockstep
    control_period: 0.002          # T0 [s]
    timestep: 0.001                # physics step [s]; T0 is a multiple of it
    lockstep_timeout: 5.0          # [s, wall]; 0 waits forever
    lockstep_wait_for_ground_truth: false  # true: sample 0 waits for ground-truth subscribers
    lockstep_republish_period: 0.5  # [s, wall]
    realtime_command_history: 50   # [samples] a command may lag its own sample
    realtime_diagnostics_period: 0.5  # [s, wall] command timing on /diagnostics
    realtime_missed_share_warn: 0.01  # [-] WARN above this share of samples missed
    vision_rate: 500.0             # [Hz]
    vision_latency: 0.0            # [s]
    vision_blackout: [0.0, 0.0]    # [start s, duration s] without camera frames
    vision_loss: 0.0               # probability a camera frame is lost [-]
    commands_need_camera: false    # true: controllers on the camera alone (lost frame: no command)
    command_loss: 0.0              # probability a joint command is lost [-]
    tactile_dropout: [0.0, 0.0, 0.0]  # [finger (0: none), start s, duration s] sensor reads nothing
    vision_position_noise: 0.0     # σ [m]
    vision_orientation_noise: 0.0  # σ [rad]
    tactile_force_noise: 0.0       # σ, relative [-]
    tactile_position_noise: 0.0    # σ [m]
    model_file: ''                 # the shared model (object, grasp limits); '': the default
    true_object_mass: 0.0          # [kg] simulated mass when it differs from the model; 0: same
    true_friction: 0.0             # [-] simulated μ when it differs from the model; 0: same
    lock_spin_joints: false
    seed: 0
    # η = (α_o in the object's chart, ψ, latitude, longitude on the tip) per finger; on the
    # ball α_o = (latitude, longitude) [rad]: the paper's §5 grasp η1 = (0, 170°, 180°, 0, 0),
    # η2 = (0, -50°, ...), η3 = (0, 20°, ...). Other shapes: docs/surfaces.md (charts).
    initial_contact_coordinates: [0.0, 2.9670597283903604, 3.141592653589793, 0.0, 0.0,
                                  0.0, -0.8726646259971648, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.3490658503988659, 3.141592653589793, 0.0, 0.0]
    initial_object_patches: [0, 0, 0]  # patch of each α_o on the object's surface (ball: 0)
    initial_object_position: [0.0, 0.0, 0.0]   # all zero: the scene's home keyframe
    grasp_normal_force: 1.5        # [N]
    settle_time: 0.3               # [s]
    publish_ground_truth: true
