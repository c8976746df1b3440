description: Example 1 (figure 4) with the generalised-inverse baseline, eq. (10) alone - the ball moved 60 mm along +y away from Finger Two; grasp quality degrades
# Optimal 120° grasp on the equator (longitudes 170°, -70°, 50°) at mid-lift height, where
# the workspace allows the 60 mm (../shared/findings/s5-feasibility.md).
nodes:
  simulator:
    initial_contact_coordinates: [0.0, 2.9670597283903604, 3.141592653589793, 0.0, 0.0,
                                  0.0, -1.2217304763960306, 3.141592653589793, 0.0, 0.0,
                                  0.0, 0.8726646259971648, 3.141592653589793, 0.0, 0.0]
    initial_object_position: [0.0, 0.0, 0.14]
  planner:
  object_motion_generator:
  contact_motion_generator:
    baseline: true             # contact motion off: eq. (10) generalised inverse alone
  grasp_force_optimizer:
  compliant_motion_control:
    baseline: true             # finger motion by θ̇ = J⁺ Gᵀ V_po, eq. (10), as in Example 1
goal:
  position: [0.0, 0.06, 0.0]
  relative: true
  duration: 12.0               # 5 mm/s
duration: 20.0
