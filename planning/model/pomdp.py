"""POMDP models: the generic mixed-observability form the solver works on, and the
active-detection problem of the paper built from an observation model.

Internal sign convention: **rewards, maximised** (reward = −cost). Values are converted
to a file's own convention only at the edges (``Momdp.value_sign``).

:class:`Momdp` — a POMDP with mixed observability (Ong et al.) whose observed part moves
deterministically: state (x, y) with x observed and y hidden; action a in x goes to
x' = next_x[x, a] (or ends the episode, next_x = −1), y' ~ T_a(y, ·), then z ~ O_a(y', ·);
reward R[x, a, y]. A flat POMDP is the special case with one observed state.

:class:`ActiveDetectionPomdp` — the paper's problem: x = viewpoint (observed), y = hypothesis
(hidden, static). Actions ``0 … X−1`` move to viewpoint a (reward −g(x, a), then observe
z ~ h[a, y, ·]); actions ``X … X+M−1`` decide hypothesis a − X (reward −λ·J_D(a−X, y), end).
A mask of reachable viewpoints removes the moves to unreachable ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from nvp.errors import ConfigError, InputError
from nvp.typing import BoolArray, FloatArray, IntArray

TERMINAL = -1
PROB_TOL = 1e-6


def _check_stochastic(name: str, a: FloatArray, axis: int = -1, tol: float = PROB_TOL) -> None:
    if not np.all(np.isfinite(a)) or np.any(a < -1e-12):
        raise ConfigError(f"{name} must hold finite probabilities >= 0")
    s = a.sum(axis=axis)
    if not np.allclose(s, 1.0, atol=tol):
        bad = np.unravel_index(np.argmax(np.abs(s - 1.0)), s.shape)
        raise ConfigError(f"{name} rows must sum to 1; entry {tuple(int(i) for i in bad)} sums to {s[bad]:.6g}")


@dataclass(frozen=True)
class Momdp:
    """A mixed-observability POMDP with deterministic observed transitions (reward convention).

    Attributes:
        reward: (X, A, Y) float64 R[x, a, y].
        available: (X, A) bool, the actions allowed in each observed state.
        next_x: (X, A) int64 observed successor, or ``TERMINAL`` (−1): the episode ends.
        observation: (A, Y, Z) float64 O_a[y', z] = P(z | a, y') after the transition.
        transition: (A, Y, Y) float64 T_a[y, y'], or None when the hidden state is static.
        discount: γ in (0, 1).
        initial_x: (X,) float64 distribution of the first observed state.
        initial_belief: (Y,) float64 b₀ over hidden states.
        x_names, y_names, a_names, z_names: Readable names (optional; default indices).
        value_sign: +1 if the source counts rewards, −1 if it counts costs (for reporting).
    """

    reward: FloatArray
    available: BoolArray
    next_x: IntArray
    observation: FloatArray
    transition: FloatArray | None
    discount: float
    initial_x: FloatArray
    initial_belief: FloatArray
    x_names: tuple[str, ...] = ()
    y_names: tuple[str, ...] = ()
    a_names: tuple[str, ...] = ()
    z_names: tuple[str, ...] = ()
    value_sign: float = 1.0
    key_of: IntArray = field(init=False, repr=False)
    key_action: IntArray = field(init=False, repr=False)
    key_next: IntArray = field(init=False, repr=False)
    static_actions: BoolArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        r = np.asarray(self.reward, dtype=float)
        if r.ndim != 3:
            raise ConfigError(f"reward must be (X, A, Y), got shape {r.shape}")
        nx, na, ny = r.shape
        avail = np.asarray(self.available, dtype=bool)
        nxt = np.asarray(self.next_x, dtype=np.int64)
        obs = np.asarray(self.observation, dtype=float)
        if avail.shape != (nx, na) or nxt.shape != (nx, na):
            raise ConfigError(f"available and next_x must be ({nx}, {na})")
        if obs.ndim != 3 or obs.shape[:2] != (na, ny):
            raise ConfigError(f"observation must be ({na}, {ny}, Z), got {obs.shape}")
        if not np.all(np.isfinite(r[avail])):
            raise ConfigError("rewards of available actions must be finite")
        if np.any((nxt < TERMINAL) | (nxt >= nx)):
            raise ConfigError("next_x entries must be -1 (terminal) or observed-state indices")
        if not np.all(avail.any(axis=1)):
            raise ConfigError(f"observed states {np.flatnonzero(~avail.any(axis=1)).tolist()} have no available action")
        if not 0.0 < self.discount < 1.0:
            raise ConfigError(f"discount must be in (0, 1), got {self.discount}")
        used = np.unique(np.flatnonzero((avail & (nxt >= 0)).any(axis=0)))
        _check_stochastic("observation", obs[used])
        trans = None
        static = np.ones(na, dtype=bool)
        if self.transition is not None:
            trans = np.asarray(self.transition, dtype=float)
            if trans.shape != (na, ny, ny):
                raise ConfigError(f"transition must be ({na}, {ny}, {ny}), got {trans.shape}")
            _check_stochastic("transition", trans[used])
            eye = np.eye(ny)
            static = np.array([np.allclose(t, eye, atol=1e-12) for t in trans])
            if static.all():
                trans = None
        ix = np.asarray(self.initial_x, dtype=float)
        b0 = np.asarray(self.initial_belief, dtype=float)
        if ix.shape != (nx,) or b0.shape != (ny,):
            raise ConfigError(f"initial_x must be ({nx},) and initial_belief ({ny},)")
        _check_stochastic("initial_x", ix)
        _check_stochastic("initial_belief", b0)
        # Continuation keys: one per distinct (action, observed successor) pair.
        nonterm = avail & (nxt >= 0)
        pairs = sorted({(int(a), int(nxt[x, a])) for x, a in zip(*np.nonzero(nonterm))})
        index = {p: k for k, p in enumerate(pairs)}
        key_of = np.full((nx, na), -1, dtype=np.int64)
        for x, a in zip(*np.nonzero(nonterm)):
            key_of[x, a] = index[(int(a), int(nxt[x, a]))]
        names = {
            "x_names": self.x_names or tuple(str(i) for i in range(nx)),
            "y_names": self.y_names or tuple(str(i) for i in range(ny)),
            "a_names": self.a_names or tuple(str(i) for i in range(na)),
            "z_names": self.z_names or tuple(str(i) for i in range(obs.shape[2])),
        }
        values = {
            "reward": r,
            "available": avail,
            "next_x": nxt,
            "observation": obs,
            "transition": trans,
            "initial_x": ix / ix.sum(),
            "initial_belief": b0 / b0.sum(),
            "key_of": key_of,
            "key_action": np.array([p[0] for p in pairs], dtype=np.int64),
            "key_next": np.array([p[1] for p in pairs], dtype=np.int64),
            "static_actions": static,
        }
        for k, v in values.items():
            if isinstance(v, np.ndarray):
                v = np.array(v)  # our own read-only copy: the caller's arrays stay writable
                v.setflags(write=False)
            object.__setattr__(self, k, v)
        for k, v in names.items():
            object.__setattr__(self, k, tuple(v))

    @property
    def n_x(self) -> int:
        return int(self.reward.shape[0])

    @property
    def n_a(self) -> int:
        return int(self.reward.shape[1])

    @property
    def n_y(self) -> int:
        return int(self.reward.shape[2])

    @property
    def n_z(self) -> int:
        return int(self.observation.shape[2])

    @property
    def n_keys(self) -> int:
        return len(self.key_action)

    @property
    def terminal(self) -> BoolArray:
        """(X, A) bool: available actions that end the episode."""
        ends: BoolArray = self.available & (self.next_x == TERMINAL)
        return ends

    def predict(self, a: int, b: FloatArray) -> FloatArray:
        """Hidden-state prediction Σ_y b(y) T_a(y, ·): (Y,) or, for b (N, Y), (N, Y)."""
        if self.transition is None or self.static_actions[a]:
            return b
        predicted: FloatArray = b @ self.transition[a]
        return predicted

    def reward_range(self) -> tuple[float, float]:
        """(min, max) reward over available actions."""
        r = self.reward[self.available]
        return float(r.min()), float(r.max())


@dataclass(frozen=True, init=False)
class ActiveDetectionPomdp:
    """The paper's active-detection problem (costs, not rewards, in these fields).

    Attributes:
        h: (X, M, Z) float64 observation model h_z(x, c, r, ψ∅); rows over z sum to 1, no zeros.
        move_cost: (X, X) float64 g(x, x') (diagonal: the cost of staying).
        decision_cost: (M, M) float64 λ·J_D, rows = decision, columns = truth.
        prior: (M,) float64 p₀.
        discount: γ (authors: 0.99).
        mask: (X,) bool reachable viewpoints (moves elsewhere are not allowed).
        start: (X,) float64 distribution of the start viewpoint (default uniform over reachable).
        movement: (X, X) float64 g_M(x, x') (for reporting movement); default move_cost − g₀.
        labels: Hypothesis labels (M,).
        source: Where h came from (e.g. ``"synthetic(seed=0)"`` or ``"perception"``).
        g0: The measurement cost g₀ inside move_cost (for reporting measurements × g₀).

    The constructor takes array-likes and checks them; None for ``mask``, ``start`` or ``movement``
    asks for the default above. The fields always hold the checked, read-only float64/bool arrays.
    """

    h: FloatArray
    move_cost: FloatArray
    decision_cost: FloatArray
    prior: FloatArray
    discount: float
    mask: BoolArray
    start: FloatArray
    movement: FloatArray
    labels: tuple[str, ...]
    source: str
    g0: float

    def __init__(
        self,
        h: npt.ArrayLike,
        move_cost: npt.ArrayLike,
        decision_cost: npt.ArrayLike,
        prior: npt.ArrayLike,
        discount: float = 0.99,
        mask: npt.ArrayLike | None = None,
        start: npt.ArrayLike | None = None,
        movement: npt.ArrayLike | None = None,
        labels: tuple[str, ...] = (),
        source: str = "unspecified",
        g0: float = 1.0,
    ) -> None:
        for k, raw in (("discount", discount), ("source", source), ("g0", g0)):
            object.__setattr__(self, k, raw)
        h = np.asarray(h, dtype=float)
        if h.ndim != 3:
            raise InputError(f"observation model h must be (X, M, Z), got shape {h.shape}")
        nx, m, _ = h.shape
        if not np.all(np.isfinite(h)) or np.any(h <= 0):
            raise InputError("observation model h must be finite with no zero entries (smooth it first)")
        if not np.allclose(h.sum(axis=2), 1.0, atol=1e-6):
            raise InputError("every row h[x, hypothesis, :] must sum to 1 over observations")
        g = np.asarray(move_cost, dtype=float)
        jd = np.asarray(decision_cost, dtype=float)
        if g.shape != (nx, nx):
            raise InputError(f"move_cost must be ({nx}, {nx}) for {nx} viewpoints, got {g.shape}")
        if jd.shape != (m, m):
            raise InputError(f"decision_cost must be ({m}, {m}) for {m} hypotheses, got {jd.shape}")
        if not np.all(np.isfinite(jd)) or np.any(jd < 0):
            raise InputError("decision costs must be finite and >= 0")
        mask = np.ones(nx, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if mask.shape != (nx,) or not mask.any():
            raise InputError(f"mask must be ({nx},) bool with at least one reachable viewpoint")
        if np.any(~np.isfinite(g[np.ix_(mask, mask)])) or np.any(g[np.ix_(mask, mask)] <= 0):
            raise InputError("move costs between reachable viewpoints must be finite and > 0")
        prior = np.asarray(prior, dtype=float)
        if prior.shape != (m,) or np.any(prior < 0) or prior.sum() <= 0:
            raise InputError(f"prior must be ({m},) non-negative")
        start = mask / mask.sum() if start is None else np.asarray(start, dtype=float)
        if start.shape != (nx,) or np.any(start < 0) or start.sum() <= 0:
            raise InputError(f"start must be a ({nx},) distribution")
        if movement is None:
            mv = np.where(np.isfinite(g), np.maximum(g - g0, 0.0), np.inf)
            np.fill_diagonal(mv, 0.0)
        else:
            mv = np.asarray(movement, dtype=float)
        if mv.shape != (nx, nx):
            raise InputError(f"movement must be ({nx}, {nx}), got {mv.shape}")
        labels = labels or tuple(f"H{i}" for i in range(m))
        if len(labels) != m:
            raise InputError(f"need {m} hypothesis labels, got {len(labels)}")
        for k, v in (
            ("h", h),
            ("move_cost", g),
            ("decision_cost", jd),
            ("prior", prior / prior.sum()),
            ("mask", mask),
            ("start", start / start.sum()),
            ("movement", mv),
        ):
            v = np.array(v)  # our own read-only copy: the caller's arrays stay writable
            v.setflags(write=False)
            object.__setattr__(self, k, v)
        object.__setattr__(self, "labels", tuple(labels))

    @property
    def n_viewpoints(self) -> int:
        return int(self.h.shape[0])

    @property
    def n_hypotheses(self) -> int:
        return int(self.h.shape[1])

    @property
    def n_observations(self) -> int:
        return int(self.h.shape[2])

    def move_action(self, x_next: int) -> int:
        return int(x_next)

    def decide_action(self, hypothesis: int) -> int:
        return self.n_viewpoints + int(hypothesis)

    def describe_action(self, a: int) -> tuple[str, int]:
        """("move", viewpoint) or ("decide", hypothesis) for a Momdp action index."""
        return ("move", int(a)) if a < self.n_viewpoints else ("decide", int(a) - self.n_viewpoints)

    def with_mask(self, mask: npt.ArrayLike | None) -> ActiveDetectionPomdp:
        """The same problem with another mask of reachable viewpoints (start restricted to it)."""
        m = np.ones(self.n_viewpoints, bool) if mask is None else np.asarray(mask, bool)
        start = self.start * m
        start = m / m.sum() if start.sum() <= 0 else start
        return ActiveDetectionPomdp(
            self.h,
            self.move_cost,
            self.decision_cost,
            self.prior,
            self.discount,
            m,
            start,
            self.movement,
            self.labels,
            self.source,
            self.g0,
        )

    def with_prior(self, prior: npt.ArrayLike) -> ActiveDetectionPomdp:
        """The same problem with another prior p₀."""
        return ActiveDetectionPomdp(
            self.h,
            self.move_cost,
            self.decision_cost,
            prior,
            self.discount,
            self.mask,
            self.start,
            self.movement,
            self.labels,
            self.source,
            self.g0,
        )

    def to_momdp(self, first_measurement: bool = False) -> Momdp:
        """The mixed-observability POMDP: X observed viewpoints, M hidden hypotheses, X + M actions.

        Args:
            first_measurement: Start where the episodes start. An episode measures at its start
                viewpoint v before it consults the policy, so the policy is first asked at
                (v, T(p₀, v, z₁)), not at (v, p₀). With this flag each start viewpoint v (the
                support of ``start``) gets a start state ``start@v`` (indices X, X + 1, …) whose
                one action is that free first measurement — "move" to v at the measurement cost
                g₀ — and the roots are the start states: the solver's trials begin at the
                post-measurement beliefs weighted by P(z₁), and its bounds are on the quantity an
                episode measures (its first measurement included). The start states share the
                viewpoints' continuation keys, so no alpha vectors are added.
        """
        nx, m, _ = self.h.shape
        na = nx + m
        starts = np.flatnonzero(self.start > 0) if first_measurement else np.zeros(0, dtype=np.int64)
        ns = nx + len(starts)
        reward = np.zeros((ns, na, m))
        reward[:nx, :nx, :] = -np.where(np.isfinite(self.move_cost), self.move_cost, 0.0)[:, :, None]
        reward[:nx, nx:, :] = -self.decision_cost[None, :, :]
        available = np.zeros((ns, na), dtype=bool)
        available[:nx] = True
        available[:nx, :nx] = self.mask[None, :]
        next_x = np.full((ns, na), TERMINAL, dtype=np.int64)
        next_x[:nx, :nx] = np.arange(nx)[None, :]
        for k, v in enumerate(starts):
            available[nx + k, v] = True
            next_x[nx + k, v] = v
            reward[nx + k, v, :] = -self.g0
        initial_x = np.concatenate([np.zeros(nx), self.start[starts]]) if first_measurement else self.start
        observation = np.empty((na, m, self.n_observations))
        observation[:nx] = self.h
        observation[nx:] = 1.0 / self.n_observations
        return Momdp(
            reward,
            available,
            next_x,
            observation,
            None,
            self.discount,
            initial_x,
            self.prior,
            x_names=tuple(f"v{i}" for i in range(nx)) + tuple(f"start@v{v}" for v in starts),
            y_names=self.labels,
            a_names=tuple(f"move_v{i}" for i in range(nx)) + tuple(f"decide_{l}" for l in self.labels),
            z_names=tuple(f"z{i}" for i in range(self.n_observations)),
            value_sign=-1.0,
        )


def build_active_detection(
    h: npt.ArrayLike,
    move_cost: npt.ArrayLike,
    decision_cost: npt.ArrayLike,
    prior: npt.ArrayLike | None = None,
    discount: float = 0.99,
    mask: npt.ArrayLike | None = None,
    start: int | FloatArray | None = None,
    movement: npt.ArrayLike | None = None,
    labels: tuple[str, ...] = (),
    source: str = "unspecified",
    g0: float = 1.0,
) -> ActiveDetectionPomdp:
    """The active-detection POMDP from an observation model and costs.

    Args:
        h: (X, M, Z) observation model. move_cost: (X, X) g. decision_cost: (M, M) λ·J_D.
        prior: (M,) p₀ (default uniform). discount: γ. mask: (X,) reachable viewpoints.
        start: a start viewpoint index, a (X,) distribution, or None (uniform over reachable).
        movement: (X, X) g_M for reporting. labels: hypothesis names. source: provenance of h.
        g0: the measurement cost included in move_cost.
    """
    h = np.asarray(h, dtype=float)
    nx, m = h.shape[:2]
    if prior is None:
        prior = np.full(m, 1.0 / m)
    if start is not None and np.ndim(start) == 0:
        s = np.zeros(nx)
        s[int(start)] = 1.0
        start = s
    return ActiveDetectionPomdp(h, move_cost, decision_cost, prior, discount, mask, start, movement, labels, source, g0)
