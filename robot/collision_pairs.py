"""Which link pairs of the robot are not checked for self-collision, computed by sampling.

As MoveIt's setup assistant computes an SRDF's ``disable_collisions`` (``compute_default_collisions``),
for the derived robot of a profile (held joints locked, non-chain joints baked):

* **adjacent**: the two links of a joint (parent and child);
* **rigid**: two links moved by the same chain joint (the derivation fixed everything between
  them, so they cannot come closer than they are built);
* **default**: in contact at the ready configuration and in almost every sampled one (else the
  ready pose is in self-collision: an error);
* **always**: in contact in at least :attr:`PairSampling.always_fraction` of random configurations;
* **never**: never in contact in :attr:`PairSampling.samples` random configurations.

Only pairs with at least one link moving with the chain matter (the rest of the robot is fixed).
A profile may name an SRDF (``collision.srdf``, the PR2's of example-robot-data): its pairs are
then taken as they are, and only the pairs it cannot know are sampled: those with a link the
derivation added (the wrist camera). The result is cached per profile (with its ready pose) and
held-joint values (``~/.cache/nvp/urdf/``).

The sampling checks the profile first (:mod:`robot.mount_check`: ready pose within the joint
limits, camera not inside a link), and a ready configuration with a pair in contact that is
not in contact almost everywhere ("always") is a self-collision: ConfigError naming
``ready.q`` (MoveIt's "default" pairs come from a zero pose nobody chose; here the ready pose
is the profile's, so a contact there is a mistake, not a design).
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from nvp.errors import ConfigError
from nvp.io import atomic_write_text, config_hash
from nvp.paths import cache_dir
from robot._quiet import import_pybullet, quiet_c_output
from robot.description import RobotConfig, resolved_urdf
from robot.mount_check import check_camera_mount, check_ready_limits
from robot.profile import resolve_source

Pair = frozenset[str]


@dataclass(frozen=True)
class PairSampling:
    """How the disabled pairs are sampled.

    Attributes:
        samples: Random configurations (MoveIt's default sampling density is 10 000).
        always_fraction: A pair in contact in at least this share of them is "always" in contact.
        seed: Seed of the sampled configurations.
    """

    samples: int = 10_000
    always_fraction: float = 0.95
    seed: int = 0


def _srdf_pairs(config: RobotConfig) -> set[Pair]:
    """The SRDF's disabled pairs (ConfigError naming collision.srdf if it is missing or does not parse)."""
    path = resolve_source(config.profile.srdf)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(
            f"robot profile {config.profile.path}: collision.srdf {path} cannot be read ({exc})"
        ) from None
    pairs: set[Pair] = set()
    for el in root.iter("disable_collisions"):
        a, b = el.get("link1"), el.get("link2")
        if a is not None and b is not None:
            pairs.add(frozenset((a, b)))
    return pairs


def _source_links(config: RobotConfig) -> set[str]:
    """The links of the profile's source URDF (the derivation adds the camera's)."""
    root = ET.parse(resolve_source(config.profile.source)).getroot()
    return {str(el.get("name")) for el in root.findall("link")}


def _load(p, config: RobotConfig, cid: int) -> tuple[int, dict[int, str], dict[int, int], list[int]]:  # type: ignore[no-untyped-def]
    with quiet_c_output():
        body = p.loadURDF(
            str(resolved_urdf(config)),
            useFixedBase=True,
            flags=p.URDF_USE_SELF_COLLISION,
            physicsClientId=cid,
        )
    names = {-1: p.getBodyInfo(body, physicsClientId=cid)[0].decode()}
    parent: dict[int, int] = {}
    index: dict[str, int] = {}
    for i in range(p.getNumJoints(body, physicsClientId=cid)):
        info = p.getJointInfo(body, i, physicsClientId=cid)
        names[i] = info[12].decode()
        parent[i] = info[16]
        index[info[1].decode()] = i
    return body, names, parent, [index[j] for j in config.joint_names]


def sample_disabled_pairs(config: RobotConfig, sampling: PairSampling | None = None) -> dict[str, list[list[str]]]:
    """The disabled pairs of ``config``'s robot by reason (``adjacent``, ``rigid``, ``default``,
    ``always``, ``never``, and ``srdf`` for a profile with an SRDF), each a sorted list of [link, link]."""
    sampling = sampling or PairSampling()
    p = import_pybullet()
    with quiet_c_output():
        cid = p.connect(p.DIRECT)
    try:
        body, names, parent, chain = _load(p, config, cid)
        lower, upper = [], []
        for i in chain:
            info = p.getJointInfo(body, i, physicsClientId=cid)
            lo, hi = info[8], info[9]
            lower.append(lo if lo <= hi else -np.pi)
            upper.append(hi if lo <= hi else np.pi)
        check_ready_limits(config, np.array(lower), np.array(upper))
        for i, v in zip(chain, config.profile.ready_q):
            p.resetJointState(body, i, float(v), physicsClientId=cid)
        check_camera_mount(config, p, body, cid, names)
        p.setPhysicsEngineParameter(contactBreakingThreshold=0.001, physicsClientId=cid)
        links = sorted(names)
        moving = {chain[0]}
        for i in links:
            j = i
            while j >= 0 and j not in moving:
                j = parent.get(j, -1)
            if j in moving:
                moving.add(i)
        # the link each link rides on: its nearest ancestor moved by a chain joint (or the base)
        chain_set = set(chain)

        def carrier(i: int) -> int:
            while i >= 0 and i not in chain_set:
                i = parent.get(i, -1)
            return i

        srdf = _srdf_pairs(config) if config.profile.srdf else set()
        known = _source_links(config) if config.profile.srdf else set()
        out: dict[str, set[tuple[str, str]]] = {k: set() for k in ("adjacent", "rigid", "default", "always", "never")}

        def key(a: int, b: int) -> tuple[str, str]:
            x, y = sorted((names[a], names[b]))
            return (x, y)

        todo = []
        for a in links:
            for b in links:
                if a >= b or (a not in moving and b not in moving):
                    continue
                if carrier(a) == carrier(b):
                    out["rigid"].add(key(a, b))
                elif config.profile.srdf and names[a] in known and names[b] in known:
                    continue  # the SRDF decides
                elif parent.get(b) == a or parent.get(a) == b:
                    out["adjacent"].add(key(a, b))
                else:
                    todo.append((a, b))
        wanted = set(todo)
        for a, b in todo:
            p.setCollisionFilterPair(body, body, a, b, 1, physicsClientId=cid)

        def touching(q: np.ndarray) -> dict[tuple[int, int], float]:
            """The wanted pairs in contact at q and their depth (m)."""
            for i, v in zip(chain, q):
                p.resetJointState(body, i, float(v), physicsClientId=cid)
            p.performCollisionDetection(physicsClientId=cid)
            hits: dict[tuple[int, int], float] = {}
            for c in p.getContactPoints(bodyA=body, bodyB=body, physicsClientId=cid):
                if c[8] < 0.0:
                    pair = (min(c[3], c[4]), max(c[3], c[4]))
                    if pair in wanted:
                        hits[pair] = max(hits.get(pair, 0.0), -float(c[8]))
            return hits

        at_ready = touching(config.profile.ready_q)
        rng = np.random.default_rng(sampling.seed)
        counts = dict.fromkeys(todo, 0)
        for _ in range(sampling.samples):
            for pair in touching(rng.uniform(lower, upper)):
                counts[pair] += 1
        always = {pair for pair, n in counts.items() if n >= sampling.always_fraction * sampling.samples}
        # A pair in contact at the ready configuration is "default" (disabled) only if it is in
        # contact almost everywhere (built touching); otherwise the ready pose is in collision.
        clash = sorted((depth, pair) for pair, depth in at_ready.items() if pair not in always)
        if clash:
            depth, (a, b) = clash[-1]
            raise ConfigError(
                f"robot profile {config.profile.path or config.profile.name}: ready.q is in self-collision: "
                f"{names[a]} touches {names[b]} ({1e3 * depth:.0f} mm deep): choose a collision-free ready pose"
            )
        out["default"] = {key(*pair) for pair in at_ready}
        for pair, n in counts.items():
            if pair in at_ready:
                continue
            if pair in always:
                out["always"].add(key(*pair))
            elif n == 0:
                out["never"].add(key(*pair))
        result = {k: sorted([list(x) for x in v]) for k, v in out.items()}
        if config.profile.srdf:
            result["srdf"] = sorted(sorted(x) for x in srdf)
        return result
    finally:
        p.disconnect(physicsClientId=cid)


@lru_cache(maxsize=8)
def disabled_pairs(config: RobotConfig | None = None) -> frozenset[Pair]:
    """Unordered link-name pairs never checked for self-collision (sampled once, then cached)."""
    config = config or RobotConfig()
    sampling = PairSampling()
    key = config_hash(
        config.profile.key(),
        config.profile.ready,  # the "default" pairs and the checks of the ready pose depend on it
        sorted(config.held_values.items()),
        sampling,
        str(resolved_urdf(config)),
    )
    path = cache_dir("urdf") / f"{config.profile.name}_disabled_pairs_{key}.json"
    if path.exists():
        by_reason = json.loads(path.read_text())
    else:
        by_reason = sample_disabled_pairs(config, sampling)
        atomic_write_text(path, json.dumps(by_reason, indent=1))
    return frozenset(frozenset(pair) for pairs in by_reason.values() for pair in pairs)
