"""Thin entry points: the ``nvp`` CLI (one module per subcommand) and the ROS 2 processes. The
composition root: may import every layer; nothing imports it."""
