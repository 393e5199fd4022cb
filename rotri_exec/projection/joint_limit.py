"""Joint limits and the SQP trust region as box bounds on the step."""

from __future__ import annotations

import numpy as np

from rotri_exec.projection.linear import BoxBounds


class JointLimitBox:
    """``lower + margin <= q + delta <= upper - margin`` and ``|delta| <= max_step``.

    Args:
        lower, upper: [12] joint limits [rad].
        margin: tightening of the limits [rad].
        max_step: trust region of one SQP iteration [rad] (inf-norm).
    """

    def __init__(self, lower: np.ndarray, upper: np.ndarray, margin: float = 0.0, max_step: float = np.inf):
        self.lower = np.asarray(lower, float) + margin
        self.upper = np.asarray(upper, float) - margin
        self.max_step = max_step

    def compute_qp_box(self, state) -> BoxBounds:
        q = state.q  # [T, 12] (the bounds of the variable steps are returned)
        lo = np.maximum(self.lower[None] - q, -self.max_step)
        hi = np.minimum(self.upper[None] - q, self.max_step)
        # a start outside the tightened box: allow the step that brings it back
        lo = np.minimum(lo, 0.0)
        hi = np.maximum(hi, 0.0)
        steps = state.steps
        return BoxBounds(lo[steps].ravel(), hi[steps].ravel())
