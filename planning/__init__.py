"""Planning: the decision model, its solver and file formats, the policies, camera motion, the
episode loop and the paper's experiments, in sub-packages layered in that order (see each one)."""
