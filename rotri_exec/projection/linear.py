"""The linear pieces a QP is stacked from (mink's ``Constraint`` named tuple, pink's ``Limit``).

Every constraint and cost of the projection returns one of these, in the variables
``x = delta`` [T * 12]: the change of the joint trajectory from the current
linearisation point, flattened row-major (``x[12 * t + j]`` is joint j at step t).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rotri_exec.exceptions import ShapeError


@dataclass(frozen=True)
class LinearInequality:
    """``l <= G x <= h`` (``l`` None means -inf: the one-sided form ``G x <= h``)."""

    G: np.ndarray  # [m, n]
    h: np.ndarray  # [m]
    l: np.ndarray | None = None  # [m]

    def __post_init__(self):
        m = self.G.shape[0]
        if self.G.ndim != 2 or self.h.shape != (m,) or (self.l is not None and self.l.shape != (m,)):
            raise ShapeError("LinearInequality", "G [m, n], h [m], l [m]",
                             (self.G.shape, self.h.shape, None if self.l is None else self.l.shape))

    @property
    def rows(self) -> int:
        return self.G.shape[0]

    def lower(self) -> np.ndarray:
        return np.full(self.rows, -np.inf) if self.l is None else self.l

    def violation(self, x: np.ndarray) -> float:
        """Largest violation [same unit as h] of the rows at x (0 if satisfied)."""
        if self.rows == 0:
            return 0.0
        y = self.G @ x
        return float(max(0.0, np.max(y - self.h), np.max(self.lower() - y)))


@dataclass(frozen=True)
class LinearEquality:
    """``A x = b``."""

    A: np.ndarray  # [m, n]
    b: np.ndarray  # [m]

    def __post_init__(self):
        if self.A.ndim != 2 or self.b.shape != (self.A.shape[0],):
            raise ShapeError("LinearEquality", "A [m, n], b [m]", (self.A.shape, self.b.shape))

    @property
    def rows(self) -> int:
        return self.A.shape[0]


@dataclass(frozen=True)
class BoxBounds:
    """``lower <= x <= upper`` (elementwise, proxsuite's box constraints)."""

    lower: np.ndarray  # [n]
    upper: np.ndarray  # [n]


@dataclass(frozen=True)
class QuadraticCost:
    """``0.5 x^T H x + g^T x`` (constant dropped)."""

    H: np.ndarray  # [n, n]
    g: np.ndarray  # [n]


def skew(v: np.ndarray) -> np.ndarray:
    """[3] -> [3, 3] cross-product matrix: skew(a) @ b == cross(a, b)."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
