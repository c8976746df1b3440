description: the §5 task with the distal spin joints locked - the planner must refuse it as infeasible or the controller abort it safely, never drop the ball
nodes:
  simulator:
    lock_spin_joints: true
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.0, 0.1]
  relative: true
  duration: 10.0
  expect: [UNREACHABLE, ABORTED]
duration: 20.0
