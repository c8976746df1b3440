description: Example 1 (figure 4) with CoSAM² - the same 60 mm along +y; the contact motion generator keeps the grasp quality near the optimum
nodes:
  simulator:
    initial_contact_coordinates: [0.0, 2.9670597283903604, 3.141592653589793, 0.0, 0.0,
                                  0.0, -1.2217304763960306, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.8726646259971648, 3.141592653589793, 0.0, 0.0]
    initial_object_position: [0.0, 0.0, 0.14]
  planner:
  object_motion_generator:
  contact_motion_generator:
    baseline: false
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.06, 0.0]
  relative: true
  duration: 12.0
duration: 20.0
