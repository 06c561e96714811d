"""The point-based (SARSOP-class) solver: its configuration, lower and upper bounds, alpha-vector
policies and the policy cache. Imports nothing of the project but ``nvp`` and ``planning.model``."""
