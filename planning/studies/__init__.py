"""The paper's experiments as benchmarks (Table I, the orientation study, cluttered tables) and their
reports. May import ``planning.episode`` and everything below it."""
