# A configuration c = (g_po, eta, theta, F) of the manipulation system (paper section 3).
geometry_msgs/Pose object_pose        # g_po: object pose in the palm/world frame [m]
float64[] contact_coordinates         # eta: 5 per finger, finger order [rad] (see Contact.msg)
float64[] joint_positions             # theta: joint angles [rad], order of GraspPath.joint_names
geometry_msgs/Wrench object_wrench    # F: desired wrench on the object [N, N m], object frame
uint8[] object_patches                # per finger: the patch of the object's surface (its atlas,
                                      # cosam_core.surfaces) whose chart the finger's alpha_o is
                                      # in; empty: patch 0 for every finger (the ball's one chart)
