"""The keypose heuristic (PerAct / PerAct2 / 3D Diffuser Actor, bimanual form) and its scoring.

Step ``i != 0`` is a keypose where either gripper toggles (open <-> closed), at the last
step, or where both arms are stopped: every joint velocity within ``stop_tol`` of zero,
``i`` is not ``T - 2``, and both gripper states are unchanged over ``i-2 .. i+1``; after a
stop, ``cooldown`` steps pass before the next stop counts. If the last two keyposes are
adjacent, the second-to-last is dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.exceptions import ConfigError, ShapeError


@dataclass(frozen=True)
class KeyposeConfig:
    """Attributes:
        stop_tol: joint speed below which a joint counts as stopped [rad/s].
        cooldown: steps after a stop before another stop can count (PerAct 4, PPI 10).
        open_above: openness above which a gripper counts as open.
    """

    stop_tol: float = 0.1
    cooldown: int = 4
    open_above: float = 0.5

    def __post_init__(self):
        if not self.stop_tol > 0:
            raise ConfigError(f"`stop_tol` must be > 0. Got {self.stop_tol}")
        if self.cooldown < 0:
            raise ConfigError(f"`cooldown` must be >= 0. Got {self.cooldown}")


def discover_keyposes(qd: np.ndarray, gripper: np.ndarray, config: KeyposeConfig = KeyposeConfig()) -> np.ndarray:
    """Keypose step indices of a demonstration.

    Args:
        qd: [T, 12] joint velocities [rad/s] (both arms).
        gripper: [T, 2] openness (left, right).

    Returns:
        [K] int, increasing.
    """
    qd = np.asarray(qd, float)
    g = np.asarray(gripper, float)
    if qd.ndim != 2 or g.shape != (len(qd), 2):
        raise ShapeError("gripper", f"[{len(qd)}, 2] with qd [T, n]", g.shape)
    T = len(qd)
    is_open = g > config.open_above  # [T, 2]
    still = np.all(np.abs(qd) <= config.stop_tol, axis=1)
    keys = []
    buffer = 0
    for i in range(T):
        same = (2 <= i < T - 2 and np.array_equal(is_open[i], is_open[i + 1])
                and np.array_equal(is_open[i], is_open[i - 1]) and np.array_equal(is_open[i - 2], is_open[i - 1]))
        stopped = buffer <= 0 and bool(still[i]) and i != T - 2 and same
        buffer = config.cooldown if stopped else buffer - 1
        toggled = i > 0 and not np.array_equal(is_open[i], is_open[i - 1])
        if i != 0 and (toggled or i == T - 1 or stopped):
            keys.append(i)
    if len(keys) > 1 and keys[-1] - 1 == keys[-2]:
        keys.pop(-2)
    return np.array(keys, dtype=np.int64)


@dataclass(frozen=True)
class KeyposeMatch:
    precision: float
    recall: float
    matched: int
    found: int
    expected: int


def match_keyposes(found, expected, tol: int = 1) -> KeyposeMatch:
    """Precision / recall of found keyposes against expected ones (one-to-one within ``tol`` steps)."""
    found = sorted(int(i) for i in found)
    expected = sorted(int(i) for i in expected)
    used = set()
    matched = 0
    for e in expected:
        cands = [f for f in found if abs(f - e) <= tol and f not in used]
        if cands:
            used.add(min(cands, key=lambda f: abs(f - e)))
            matched += 1
    p = matched / len(found) if found else float(not expected)
    r = matched / len(expected) if expected else 1.0
    return KeyposeMatch(p, r, matched, len(found), len(expected))
