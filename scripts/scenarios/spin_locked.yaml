description: the §5 task with the distal spin joints locked - the planner must refuse it as infeasible or the controller abort it safely, never drop the ball
nodes:
  simulator:
    lock_spin_joints: true
  planner:
  # The controller's model must know the spin joints are held (the planner has no such
  # parameter yet: it plans as if they turned, so the controller has to abort safely).
  object_motion_generator: {lock_spin_joints: true}
  contact_motion_generator: {lock_spin_joints: true}
  grasp_force_optimizer: {lock_spin_joints: true}
  compliant_motion_control: {lock_spin_joints: true}
goal:
  position: [0.0, 0.0, 0.1]
  relative: true
  duration: 10.0
  expect: [UNREACHABLE, ABORTED]
duration: 20.0
