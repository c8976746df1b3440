"""ROS-side helpers shared by the CoSAM² nodes (names, QoS, parameters, conversions)."""
