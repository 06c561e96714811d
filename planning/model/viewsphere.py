"""The viewspheres of the paper: planning viewpoints X(ρ), template and fine viewpoints.

* X(ρ): 42 planning viewpoints in the upper hemisphere (none below the table plane).
* {v_1 … v_G}: G = 48 template viewpoints on the whole sphere (VP-Tree training).
* V°(ρ): 128 fine viewpoints on the whole sphere (nominal observation model); none of
  them coincides with a template viewpoint.

Viewpoints are unit directions d from the object centroid c; the sensor sits at c + ρ·d
looking at c. Distances between viewpoints are great-circle distances on the unit sphere.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from nvp.defaults import WORKING_RADIUS
from nvp.errors import ConfigError
from nvp.sphere import (
    N_FINE,
    N_PLANNING,
    N_TEMPLATE,
    fine_directions,
    great_circle_distances,
    nearest_direction,
    planning_directions,
    template_directions,
)
from nvp.typing import FloatArray


def planning_viewpoints(n: int = N_PLANNING, min_elevation_deg: float = 0.0) -> FloatArray:
    """The planning viewpoints X: (n, 3) unit directions with elevation > min_elevation_deg."""
    return planning_directions(n, min_elevation_deg)


def template_viewpoints(n: int = N_TEMPLATE) -> FloatArray:
    """The VP-Tree template viewpoints: (n, 3) unit directions on the whole sphere."""
    return template_directions(n)


def fine_viewpoints(n: int = N_FINE) -> FloatArray:
    """The fine viewpoints V° of the nominal observation model: (n, 3) unit directions."""
    return fine_directions(n)


@dataclass(frozen=True)
class Viewsphere:
    """A discretised viewsphere around an object.

    Attributes:
        directions: (N, 3) float64 unit directions (object frame = world axes at the centroid).
        radius: ρ in metres.
    """

    directions: FloatArray
    radius: float = WORKING_RADIUS
    _gcd: FloatArray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        d = np.asarray(self.directions, dtype=float)
        d = d / np.linalg.norm(d, axis=1, keepdims=True)
        object.__setattr__(self, "directions", d)
        object.__setattr__(self, "_gcd", great_circle_distances(d))
        if not np.isfinite(self.radius) or self.radius <= 0:
            raise ConfigError(f"viewsphere radius must be a positive number of metres, got {self.radius}")

    def __len__(self) -> int:
        return len(self.directions)

    @property
    def great_circle(self) -> FloatArray:
        """(N, N) great-circle distances gcd(x, x') on the unit sphere."""
        return self._gcd

    def positions(self, center: npt.ArrayLike, radius: float | None = None) -> FloatArray:
        """(N, 3) sensor positions c + ρ·d."""
        rho = self.radius if radius is None else radius
        c: FloatArray = np.asarray(center, dtype=float)
        return c + rho * self.directions

    def nearest(self, direction: npt.ArrayLike) -> int:
        """Index of the viewpoint closest in angle to a direction from the centroid."""
        return nearest_direction(self.directions, direction)


def default_viewsphere(radius: float = WORKING_RADIUS) -> Viewsphere:
    """The 42 planning viewpoints at radius ρ."""
    return Viewsphere(planning_viewpoints(), radius)
