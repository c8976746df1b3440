description: the paper's §5 experiment - lift the ball 100 mm along z while the contact motion generator drives the contacts to the equilateral triangle (figures 6-8)
# The simulator starts at the §5 grasp of simulator.yaml: η1 = (0, 170°, 180°, 0, 0),
# η2 = (0, -50°, ...), η3 = (0, 20°, ...); the ball centre 90 mm above the palm.
nodes:
  simulator:
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.0, 0.1]    # the screw ξ = [0 0 1 0 0 0]ᵀ, θ = 100 mm
  relative: true
  duration: 10.0
duration: 20.0
