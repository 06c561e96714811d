"""Robot layer: the PR2 arm model (Pinocchio), IK (mink), the pybullet world, ROS 2 nodes."""
