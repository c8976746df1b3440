"""The mechanics of CoSAM² (paper §2), free of ROS: numpy and Pinocchio only."""

__version__ = '0.1.0'
