"""The observation space Z of the VP-Tree detector: template (l, g) ↔ observation index z.

The detector's output is the index of its top template P_{g,l}, kept with its viewpoint only
for objects of interest (they come first in D; 0-based here)::

    z = (l − 1)·G + g − 1        if l ≤ |I|
    z = G·|I| + (l − |I|) − 1    if l > |I|      →  |Z| = G·|I| + |D| − |I|

The nominal model counts every (v, c, ψ) over |Z| + 1 slots: the |Z| observations and, last,
"no observation" (a crop too small to classify, or no match; see :func:`count_slot`). The
occlusion state ψ ∈ Ψ (:mod:`perception.occlusion`) is the other half of a measurement (z, ψ).
"""

from __future__ import annotations


def n_observations(n_views: int, n_models: int, n_interest: int) -> int:
    """|Z| = G·|I| + |D| − |I|."""
    return n_views * n_interest + n_models - n_interest


def observation_index(model: int, view: int, n_views: int, n_interest: int) -> int:
    """The paper's Z index of template P_{g,l} (0-based model l − 1 and view g − 1)."""
    if model < n_interest:
        return model * n_views + view
    return n_views * n_interest + (model - n_interest)


def decode_observation(z: int, n_views: int, n_interest: int) -> tuple[int, int | None]:
    """(model index, view index or None) of an observation z (inverse of observation_index)."""
    if z < n_views * n_interest:
        return z // n_views, z % n_views
    return n_interest + (z - n_views * n_interest), None


def count_slot(z: int | None, n_obs: int) -> int:
    """The histogram slot of a detector output: z itself, or |Z| (the last) for no observation."""
    return n_obs if z is None else z
