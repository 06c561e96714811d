"""A problem solved exactly, for the bound tests: a two-state tiger whose "open" actions end the episode.

V* is bracketed by two independent references: the best of a set of alpha vectors, each the value of
a real plan ("listen at most n times, then decide"), so ≤ V*; and value iteration on a belief grid
with linear interpolation, started above V*, which stays ≥ V* because V* is convex.
"""

import numpy as np

from planning.model.pomdp import Momdp

GAMMA = 0.95
ACCURACY = 0.85
LISTEN = -1.0
RIGHT, WRONG = 10.0, -100.0
O_LISTEN = np.array([[ACCURACY, 1 - ACCURACY], [1 - ACCURACY, ACCURACY]])  # (Y, Z)
DECIDE = np.array([[RIGHT, WRONG], [WRONG, RIGHT]])  # (decision, Y)
P = np.linspace(0.0, 1.0, 2001)  # b(y = 0) on a grid
GRID = np.c_[P, 1.0 - P]  # (N, Y)
X0 = np.zeros(len(GRID), dtype=np.int64)


def tiger() -> Momdp:
    """Actions: 0 listen (stay, observe with ACCURACY), 1 and 2 decide y = 0 or y = 1 (terminal)."""
    reward = np.array([[[LISTEN, LISTEN], DECIDE[0], DECIDE[1]]])
    observation = np.stack([O_LISTEN, np.full((2, 2), 0.5), np.full((2, 2), 0.5)])
    return Momdp(
        reward, np.ones((1, 3), bool), np.array([[0, -1, -1]]), observation, None, GAMMA, np.ones(1), np.full(2, 0.5)
    )


def listen_continuation(next_vectors: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """C(y) = γ Σ_z O(y, z) α_{choice[z]}(y): the continuation of "listen, then plan choice[z]"."""
    return GAMMA * sum(O_LISTEN[:, z] * next_vectors[choice[z]] for z in range(2))


def plan_vectors(iterations: int = 100) -> np.ndarray:
    """Alpha vectors (K, Y) of plans "listen at most n times, then decide" (point-based backups)."""
    grid = GRID[::5]
    gam = DECIDE.copy()
    for _ in range(iterations):
        g = O_LISTEN.T[:, None, :] * gam[None, :, :]  # (Z, K, Y): O(y, z) α_k(y)
        best = np.argmax(np.einsum("ny,zky->nzk", grid, g), axis=2)  # (N, Z)
        listen = LISTEN + GAMMA * (g[0][best[:, 0]] + g[1][best[:, 1]])
        cand = np.vstack([DECIDE, listen])
        gam = np.unique(cand[np.argmax(grid @ cand.T, axis=1)], axis=0)
    return gam


def interpolated_value(iterations: int = 600) -> np.ndarray:
    """V on GRID by value iteration with linear interpolation, started above V*: (N,), ≥ V*."""
    v = np.full(len(P), RIGHT)
    pz = GRID @ O_LISTEN  # (N, Z)
    post = [P * O_LISTEN[0, z] / pz[:, z] for z in range(2)]
    decide = (GRID @ DECIDE.T).max(axis=1)
    for _ in range(iterations):
        listen = LISTEN + GAMMA * sum(pz[:, z] * np.interp(post[z], P, v) for z in range(2))
        v = np.maximum(decide, listen)
    return v


def references() -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) references of V* on GRID; checked to agree within 5e-3."""
    lower = (GRID @ plan_vectors().T).max(axis=1)
    upper = interpolated_value()
    assert np.all(lower <= upper + 1e-9)
    assert (upper - lower).max() < 5e-3
    return lower, upper
