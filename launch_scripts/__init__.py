"""Thin entry points: the ``nvp`` CLI, ROS 2 processes, experiment runners."""
