"""One episode: the detection stack, the episode loop (Algorithm 1), scenes, run folders and their
reports. May import everything below it: ``planning.motion``, ``planning.policies``, ``perception``, ``robot``."""
