"""The view-selection policies: static, random walk, greedy MI (the baselines) and NVP (the solver's
policy) behind one interface. May import ``planning.model``, ``planning.solver`` and ``nvp``."""
