# The paper's Example 1 grasp: three fingers 120° apart on the equator of a ball
# (radius 0.05 m, mass 0.2 kg), point contacts with friction mu = 0.5, holding it
# against gravity (-z of the object frame). Least squared force: each finger pushes
# m g / (3 mu) = 1.308 N along its normal and carries m g / 3 = 0.654 N tangentially.
# Try:  cosam grasp-forces ros_ws/src/cosam_core/examples/ball_three_fingers.yaml
object_wrench: [0.0, 0.0, 1.962, 0.0, 0.0, 0.0]   # F [N, N·m]: +m g along +z
contacts:
  - position: [0.0, 0.05, 0.0]                    # finger 1 at azimuth 90° [m]
    normal: [0.0, -1.0, 0.0]                      # inward: into the ball
    model: pcwf
    mu: 0.5
  - position: [-0.0433013, -0.025, 0.0]           # finger 2 at azimuth 210°
    normal: [0.8660254, 0.5, 0.0]
    model: pcwf
    mu: 0.5
  - position: [0.0433013, -0.025, 0.0]            # finger 3 at azimuth 330°
    normal: [-0.8660254, 0.5, 0.0]
    model: pcwf
    mu: 0.5
hand:
  # A simple hand: each finger's three joints act on its own contact force through a
  # 6 cm lever (tau = J^T x + g_ext), J is 9 x 9 block diagonal [m].
  jacobian:
    - [0.06, 0, 0, 0, 0, 0, 0, 0, 0]
    - [0, 0.06, 0, 0, 0, 0, 0, 0, 0]
    - [0, 0, 0.06, 0, 0, 0, 0, 0, 0]
    - [0, 0, 0, 0.06, 0, 0, 0, 0, 0]
    - [0, 0, 0, 0, 0.06, 0, 0, 0, 0]
    - [0, 0, 0, 0, 0, 0.06, 0, 0, 0]
    - [0, 0, 0, 0, 0, 0, 0.06, 0, 0]
    - [0, 0, 0, 0, 0, 0, 0, 0.06, 0]
    - [0, 0, 0, 0, 0, 0, 0, 0, 0.06]
  g_ext: [0.0, 0.01, 0.0, 0.0, 0.01, 0.0, 0.0, 0.01, 0.0]   # finger weights [N·m]
  effort_lower: [-0.3, -0.3, -0.3, -0.3, -0.3, -0.3, -0.3, -0.3, -0.3]   # [N·m]
  effort_upper: [0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3, 0.3]
max_normal_force: 10.0     # [N], used by objective max_margin
objective: min_force       # or max_margin
solver: daqp
