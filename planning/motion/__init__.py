"""Moving the wrist camera: arm motion (OMPL), camera motion with the adaptive radius, the arm stack,
the rigs and reachability. May import ``robot``, ``planning.model`` and ``nvp``; never ``perception``."""
