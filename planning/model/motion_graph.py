"""The viewsphere motion graph and the movement cost g(x, x') (paper: "Mobility").

Viewpoints X(ρ) are the nodes; an edge joins two viewpoints the sensor can move between
in one time step. With the all-pairs shortest paths (Floyd–Warshall, scipy) over edge
lengths gcd(x, x') (great-circle distance on the unit sphere),

    g(x, x') = g_M(x, x') + g₀,     g₀ = 1 (the measurement cost),

and staying at the same viewpoint costs g₀ + ``stay_extra`` (the paper's formula gives
g₀; the authors' code charged 1 + 2, which is the default here because repeated views
from one pose are far from independent in reality; set ``stay_extra=0`` for the formula).

By default every pair of viewpoints is joined (``max_step_angle = π``), so g_M is the
great-circle distance itself, as in the paper's experiments. A smaller ``max_step_angle``
(or an explicit adjacency) restricts steps to nearby viewpoints and g_M becomes the
shortest path on the graph.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.sparse.csgraph import floyd_warshall

from nvp.errors import ConfigError
from nvp.sphere import great_circle_distances
from nvp.typing import BoolArray, FloatArray, IntArray
from planning.model.viewsphere import planning_viewpoints


@dataclass(frozen=True)
class MotionGraphConfig:
    """Movement costs on the viewsphere.

    Attributes:
        g0: Measurement cost g₀ > 0 (paper: 1).
        stay_extra: Extra cost of re-measuring from the same viewpoint (authors' code: 2).
        max_step_angle: Largest great-circle step (rad) that is one edge; π joins all pairs.
    """

    g0: float = 1.0
    stay_extra: float = 2.0
    max_step_angle: float = float(np.pi)

    def __post_init__(self) -> None:
        if not np.isfinite(self.g0) or self.g0 <= 0:
            raise ConfigError(f"g0 must be > 0 (it stops endless free measurements), got {self.g0}")
        if not np.isfinite(self.stay_extra) or self.stay_extra < 0:
            raise ConfigError(f"stay_extra must be >= 0, got {self.stay_extra}")
        if not (self.max_step_angle > 0):
            raise ConfigError(f"max_step_angle must be > 0 rad, got {self.max_step_angle}")


@dataclass(frozen=True)
class MotionGraph:
    """Viewpoints, their one-step edges and all-pairs movement costs.

    Attributes:
        directions: (X, 3) float64 unit viewpoint directions.
        adjacency: (X, X) bool, True where one step joins two viewpoints (diagonal False).
        config: The costs.
        path_length: (X, X) float64 g_M(x, x'), shortest path length over edges (inf if none).
    """

    directions: FloatArray
    adjacency: BoolArray
    config: MotionGraphConfig = MotionGraphConfig()
    path_length: FloatArray = field(init=False, repr=False)
    great_circle: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        d = np.asarray(self.directions, dtype=float)
        if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0 or not np.all(np.isfinite(d)):
            raise ConfigError(f"viewpoint directions must be a finite (X, 3) array, got shape {d.shape}")
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        adj = np.asarray(self.adjacency, dtype=bool)
        if adj.shape != (len(d), len(d)):
            raise ConfigError(f"adjacency must be ({len(d)}, {len(d)}), got {adj.shape}")
        adj = (adj | adj.T) & ~np.eye(len(d), dtype=bool)
        gcd = great_circle_distances(d)
        weights = np.where(adj, np.maximum(gcd, 1e-12), 0.0)  # csgraph: 0 = no edge
        paths = floyd_warshall(weights, directed=False)
        np.fill_diagonal(paths, 0.0)
        for name, value in (("directions", d), ("adjacency", adj), ("path_length", paths), ("great_circle", gcd)):
            value = np.array(value)  # our own read-only copy: the caller's arrays stay writable
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    @staticmethod
    def build(
        directions: npt.ArrayLike | None = None,
        config: MotionGraphConfig = MotionGraphConfig(),
        adjacency: BoolArray | None = None,
    ) -> MotionGraph:
        """The motion graph of ``directions`` (default: the 42 planning viewpoints).

        Args:
            directions: (X, 3) unit directions.
            config: Costs and the one-step angle.
            adjacency: (X, X) bool edges (e.g. from the robot layer); default: pairs at most
                ``config.max_step_angle`` apart.
        """
        d = planning_viewpoints() if directions is None else np.asarray(directions, dtype=float)
        if adjacency is None:
            adjacency = great_circle_distances(d) <= config.max_step_angle + 1e-12
        return MotionGraph(d, adjacency, config)

    def __len__(self) -> int:
        return len(self.directions)

    @property
    def connected(self) -> bool:
        return bool(np.all(np.isfinite(self.path_length)))

    @property
    def cost(self) -> FloatArray:
        """(X, X) float64 g(x, x') = g_M(x, x') + g₀, and g₀ + stay_extra on the diagonal."""
        g = self.path_length + self.config.g0
        np.fill_diagonal(g, self.config.g0 + self.config.stay_extra)
        return g

    def move_cost(self, x: int, x_next: int) -> float:
        """g(x, x') for one pair."""
        if x == x_next:
            return self.config.g0 + self.config.stay_extra
        return float(self.path_length[x, x_next] + self.config.g0)

    def movement(self, x: int, x_next: int) -> float:
        """The movement part g_M(x, x') (rad on the unit sphere; 0 when staying)."""
        return float(self.path_length[x, x_next])

    def nearest(self, x: int, candidates: npt.ArrayLike, rel_tolerance: float = 0.0) -> IntArray:
        """Candidates at the smallest movement g_M from x (within a relative tolerance).

        Args:
            x: Current viewpoint.
            candidates: (X,) bool mask of allowed viewpoints.
            rel_tolerance: Keep candidates with g_M ≤ (1 + rel_tolerance)·min g_M.

        Returns:
            (K,) int indices, possibly empty.
        """
        cand = np.flatnonzero(np.asarray(candidates, dtype=bool) & np.isfinite(self.path_length[x]))
        if cand.size == 0:
            return cand
        dist = self.path_length[x, cand]
        nearest: IntArray = cand[dist <= dist.min() * (1.0 + rel_tolerance) + 1e-9]
        return nearest
