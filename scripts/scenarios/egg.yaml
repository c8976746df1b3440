description: an egg (ellipsoid 60 x 60 x 84 mm) in the §5 grasp, lifted 60 mm and turned 30° about z while the contact motion generator climbs the squeeze balance
# The simulator starts at the §5 grasp of simulator.yaml on the egg's one chart (parametric
# latitude, longitude): the contacts 170°, -50° and 20° round its equator.
model:
  object: {shape: ellipsoid, semi_axes: [0.03, 0.03, 0.042]}
nodes:
  simulator:
  planner:
  object_motion_generator:
  contact_motion_generator:
  grasp_force_optimizer:
  compliant_motion_control:
goal:
  position: [0.0, 0.0, 0.06]
  rpy: [0.0, 0.0, 0.5235987755982988]   # 30° about z
  relative: true
  duration: 10.0
duration: 20.0
