"""The decision model: hypotheses H(c, r) and costs, the belief and its Bayes update, the viewsphere,
the motion graph, the active-detection MOMDP and its builders. Imports nothing of the project but ``nvp``."""
