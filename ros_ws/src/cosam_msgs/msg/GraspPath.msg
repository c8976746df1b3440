# A feasible path c(t), t in [0, T], sampled at T0 (eq. (11)): configurations[k] = c(k T0).
std_msgs/Header header                # stamp: when it was planned; frame_id: palm/world frame
uint32 path_id                        # increases with every new plan or replan
builtin_interfaces/Time start_time    # time of sample k = 0 (simulated time)
float64 sample_period                 # T0 [s]
bool contacts_free                    # true: the contact motion generator may move contacts
string[] joint_names                  # order of GraspConfiguration.joint_positions
GraspConfiguration[] configurations   # c(k T0), k = 0 .. ceil(T / T0)
