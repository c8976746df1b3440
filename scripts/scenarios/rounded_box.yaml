description: a rounded box (60 x 50 x 70 mm, edges rounded 8 mm) held on three of its vertical edges, lifted 30 mm while the contacts roll round the edges towards the squeeze balance's optimum
# Each contact on an edge patch (docs/surfaces.md: α = (height along the edge [m], angle φ
# round it [rad])): edges -x+y, +x-y and +x+y (patches 16, 15, 14) at mid-height, φ = 0.806.
model:
  object: {shape: rounded_box, half_extents: [0.03, 0.025, 0.035], edge_radius: 0.008}
nodes:
  simulator:
    initial_contact_coordinates: [0.0, 0.8059, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.8059, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.8059, 3.141592653589793, 0.0, 0.0]
    initial_object_patches: [16, 15, 14]
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.0, 0.03]
  relative: true
  duration: 10.0
duration: 20.0
