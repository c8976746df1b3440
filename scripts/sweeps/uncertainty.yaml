# The uncertainty sweep: the §5 task (scenario paper_s5: the ball lifted 100 mm while the
# contact motion generator drives the contacts to the equilateral triangle) under sensor
# noise, model error, message loss and latency, in lockstep, over seeds.
# `cosam sweep` runs it (`cosam sweep --help`); `--ci` runs the `ci` levels only.
# Overrides: `simulator` sets the simulated world (what really happens); `controller` sets
# the four controller nodes. Model error: the simulator's `true_friction` / `true_object_mass`
# make the world differ from the shared model (cosam_description model.yaml: μ = 0.9,
# m = 80 g) that the planner and the controller believe. The controllers and the planner take
# the object pose from the object state estimator (object_pose_source estimate, their default);
# the filtered levels put the controllers on the camera alone (object_pose_source camera, the
# run script then lets a sample whose frame was lost pass without a command), which is what
# vision_filter_time_constant filters: the comparison with the estimate.
description: the §5 lift under sensor noise, model error, message loss and latency
scenario: paper_s5
goal_duration: 10.0    # [s] as paper_s5 (the planner makes it 11 s: the contacts' roll)
seeds: [1, 2, 3]       # simulator seeds (noise and losses)
success:
  position_error: 0.001   # [m] final object error
  orientation_error: 0.035  # [rad] (2°)
levels:
  - name: nominal
  - name: vision σ 0.5 mm, 0.25°
    simulator: {vision_position_noise: 0.0005, vision_orientation_noise: 0.004363}
  - name: vision σ 1 mm, 0.5°
    simulator: {vision_position_noise: 0.001, vision_orientation_noise: 0.008727}
  - name: vision σ 2 mm, 1°
    simulator: {vision_position_noise: 0.002, vision_orientation_noise: 0.017453}
  - name: vision σ 1 mm, 0.5°, camera only, filtered (τ 20 ms)
    simulator: {vision_position_noise: 0.001, vision_orientation_noise: 0.008727}
    controller: {object_pose_source: camera, vision_filter_time_constant: 0.02}
  - name: vision σ 2 mm, 1°, camera only, filtered (τ 20 ms)
    simulator: {vision_position_noise: 0.002, vision_orientation_noise: 0.017453}
    controller: {object_pose_source: camera, vision_filter_time_constant: 0.02}
  - name: tactile force σ 5%
    simulator: {tactile_force_noise: 0.05}
  - name: tactile force σ 10%
    simulator: {tactile_force_noise: 0.1}
  - name: friction -30% (μ 0.63)
    simulator: {true_friction: 0.63}
  - name: friction +30% (μ 1.17)
    simulator: {true_friction: 1.17}
  - name: ball mass -30% (56 g)
    simulator: {true_object_mass: 0.056}
  - name: ball mass +30% (104 g)
    simulator: {true_object_mass: 0.104}
  - name: message loss 5%
    simulator: {vision_loss: 0.05, command_loss: 0.05}
  - name: message loss 10%
    simulator: {vision_loss: 0.1, command_loss: 0.1}
  - name: vision latency 4 ms
    simulator: {vision_latency: 0.004}
    controller: {vision_latency: 0.004}
  - name: vision latency 10 ms
    simulator: {vision_latency: 0.01}
    controller: {vision_latency: 0.01}
  - name: all at once (vision 1 mm, tactile 5%, μ -30%, mass +30%, loss 5%, latency 4 ms)
    simulator: {vision_position_noise: 0.001, vision_orientation_noise: 0.008727,
                tactile_force_noise: 0.05, true_friction: 0.63, true_object_mass: 0.104,
                vision_loss: 0.05, command_loss: 0.05, vision_latency: 0.004}
    controller: {vision_latency: 0.004}
  # The controllers and the planner on the object state estimate (object_pose_source estimate,
  # the default): harder camera faults.
  - name: vision σ 5 mm, 3°   # the estimator told the camera's noise (its default: 2 mm, 1°)
    simulator: {vision_position_noise: 0.005, vision_orientation_noise: 0.05236}
    controller: {vision_position_sigma: 0.005, vision_orientation_sigma: 0.05236}
  - name: vision latency 50 ms
    simulator: {vision_latency: 0.05}
    controller: {vision_latency: 0.05}
  - name: 30% of camera frames lost
    simulator: {vision_loss: 0.3}
  - name: 1 s camera blackout mid-lift
    simulator: {vision_blackout: [6.0, 1.0]}
  - name: no camera after the grasp
    simulator: {vision_blackout: [0.5, 100000.0]}
ci:   # about 15 min here: each run is the full §5 path (~5500 samples, the contacts' roll)
  seeds: [1, 2]
  levels: ['nominal', 'tactile force σ 10%', 'message loss 10%']
