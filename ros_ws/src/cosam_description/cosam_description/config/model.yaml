# The CoSAM2 model every node reads (cosam_core.model): the grasped object and the limits of
# the grasp's forces. SI units. A scenario's `model:` section overrides single values; the run
# script hands every node the same merged file (`model_file`), and nodes given different
# models refuse to work together.
# object.shape and its sizes [m] (cosam_core.model.OBJECT_SHAPES; each shape takes only its own):
#   sphere: radius;  ellipsoid: semi_axes [a1, a2, a3];  capsule: radius, half_length (axis z);
#   rounded_box: half_extents [a1, a2, a3], edge_radius (below every half-extent).
object:
  shape: sphere           # the paper's ball (§5, Example 1)
  radius: 0.035           # R [m]
  mass: 0.08              # [kg]
  friction: 0.9           # Coulomb μ between fingertips and object [-]
grasp:
  min_normal_force: 1.0   # least normal force a desired grasp force gives each contact [N]
  max_normal_force: 5.0   # bound of the max-margin objective of Problem 2 [N]
  effort_margin: 0.8      # share of each joint's effort limit (2) a grasp force may use [-]
  friction_margin: 0.3    # desired forces lie in cones of μ (1 − friction_margin) [-]
  friction_use_limit: 0.95  # ‖f_t‖ / (μ f_n) at which the grasp monitor holds [-]
