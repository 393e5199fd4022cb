"""Hand-built joint paths shared by the timing and backend tests (not a test module)."""

import numpy as np


def wiggly_path(home: np.ndarray, T: int = 50, amplitude: float = 0.3, seed: int = 0) -> np.ndarray:
    """[T, 12] a smooth 12-DOF path around ``home``: 1-3 sine periods per joint plus a drift."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, T)
    q = np.empty((T, 12))
    for j in range(12):
        phase = rng.uniform(0, 2 * np.pi)
        q[:, j] = amplitude * (np.sin(2 * np.pi * (1 + j % 3) * s + phase) - np.sin(phase)) \
            + 0.15 * s * rng.normal()
    return home + q
