"""The robot: the arm model (Pinocchio), IK (mink on a MuJoCo twin), the pybullet world, trajectories,
the simulated arm and the ROS 2 nodes. Imports only ``nvp`` (never ``perception`` or ``planning``)."""
