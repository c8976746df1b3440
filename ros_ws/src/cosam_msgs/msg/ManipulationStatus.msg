# What the manipulation system is doing, and why it stopped if it did.
std_msgs/Header header                # stamp: sim time; frame_id: world frame

uint8 IDLE = 0                        # holding the object, no path
uint8 EXECUTING = 1                   # following a path
uint8 SAFE_HOLD = 2                   # stopped moving the object, keeping a feasible squeeze
uint8 SUCCEEDED = 3
uint8 ABORTED = 4
uint8 state

uint32 path_id                        # path being followed (0: none)
uint64 sample                         # current control sample k
float64 progress                      # fraction of the path done [0, 1]
float64 position_error                # ||p_po^d - p_po^m|| [m]
float64 orientation_error             # rotation angle of R_d^T R_m [rad]
float64 grasp_quality                 # contact triangle area / optimum [-]
float64 friction_margin               # smallest distance to a cone boundary [N]
string reason                         # why the state is what it is, human readable
