"""Defaults that several layers share, defined once.

``WORKING_RADIUS`` is the viewsphere radius ρ (m) at which the arm holds the wrist camera:
the observation model h° is built at it, the episodes, studies and camera motion prefer it, and
the planning viewsphere uses it. (The paper's radius is 1 m; the PR2's arm reaches none of the
upper viewsphere there and 36–48 % of it at 0.3–0.5 m, docs/robot.md, so a model built at 1 m
was over-confident for what the camera sees: docs/results.md, "observation model radius".)
"""

from __future__ import annotations

WORKING_RADIUS: float = 0.5
