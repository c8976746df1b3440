description: the full controller graph holding the §5 initial grasp for 5 simulated seconds, no goal
nodes:
  simulator:
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
duration: 5.0
