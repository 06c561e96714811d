"""Planning layer: viewsphere, hypotheses and costs, belief, POMDP and solver, policies, arm motion, episodes."""
