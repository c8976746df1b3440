description: the full controller graph holding the ball at the optimal (equilateral) grasp, no goal - send goals with `cosam goal`
# The §5 final grasp at the start height: longitudes 170°, -70°, 50° on the ball's equator
# (the planner's goal contacts, footnote 1), so a goal needs no contact motion and a short
# one takes a few simulated seconds; the ball centre 90 mm above the palm (home keyframe).
nodes:
  simulator:
    initial_contact_coordinates: [0.0, 2.9670597283903604, 3.141592653589793, 0.0, 0.0,
                                  0.0, -1.2217304763960306, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.8726646259971648, 3.141592653589793, 0.0, 0.0]
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
