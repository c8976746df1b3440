"""MuJoCo simulator of the CoSAM² hand: ROS-free physics (`simulation`) and its node."""
