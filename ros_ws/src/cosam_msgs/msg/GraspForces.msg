# The grasp force optimiser's output for sample k + 1 (Problem 2, eq. (1)-(4)).
std_msgs/Header header                # stamp: time of sample k; frame_id: object frame
uint64 sample                         # control sample k the forces were computed from

uint8 CONTACT_FRICTIONLESS = 0
uint8 CONTACT_POINT_WITH_FRICTION = 1
uint8 CONTACT_SOFT_FINGER = 2
uint8[] contact_models                # model of each contact, in finger order

# Desired contact forces x [N] (and torsional moments [N m] for soft fingers), each in its
# contact frame (z inward normal), stacked in finger order; m = sum of the models' sizes.
float64[] contact_forces
string[] joint_names                  # joints the efforts belong to
float64[] joint_efforts               # tau = J^T x + g_ext [N m], eq. (1)
geometry_msgs/Wrench object_wrench    # G x: wrench on the object [N, N m], object frame
geometry_msgs/Wrench desired_wrench   # F^d(k+1) that was asked for [N, N m], object frame

bool feasible                         # Problem 1 has a solution (cones, efforts, equilibrium)
bool held                             # true when infeasible: last feasible forces held, scaled
float64 friction_margin               # smallest distance to a cone boundary [N]
float64[] friction_margins            # per contact [N]
string objective                      # 'min_force' or 'max_margin'
string solver_status                  # solver and status, human readable
float64 solve_time                    # [s]
