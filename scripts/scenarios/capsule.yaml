description: a capsule (radius 25 mm, 110 mm long) standing on end in the §5 grasp 10 mm above its middle, lifted 40 mm while the contacts roll round its side towards the equilateral triangle
# α_o on the side is (height z [m], angle φ [rad]) (docs/surfaces.md): the §5 angles 170°,
# -50° and 20°, each 10 mm above the middle.
model:
  object: {shape: capsule, radius: 0.025, half_length: 0.03}
nodes:
  simulator:
    initial_contact_coordinates: [0.01, 2.9670597283903604, 3.141592653589793, 0.0, 0.0,
                                  0.01, -0.8726646259971648, 3.141592653589793, 0.0, 0.0,
                                  0.01, 0.3490658503988659, 3.141592653589793, 0.0, 0.0]
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.0, 0.04]
  relative: true
  duration: 10.0
duration: 20.0
