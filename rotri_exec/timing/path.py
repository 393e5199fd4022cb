"""The geometric path of one segment: a cubic spline through its waypoints.

The spline is parametrized by cumulative chord length in joint space [rad], so the path
speed |q'(s)| is close to 1 and TOPPRA's numbers are well scaled whatever the segment's
length. It passes through every waypoint; between them it may leave the piecewise-linear
path that the checker swept, and :meth:`SegmentPath.deviation` measures by how much.
"""

from __future__ import annotations

import numpy as np
from scipy.interpolate import CubicSpline
from toppra.interpolator import AbstractGeometricPath

from rotri_exec.timing.reach import spline_eval

DEVIATION_SAMPLES = 8  # points per waypoint interval at which the deviation is measured


class SegmentPath(AbstractGeometricPath):
    """Cubic spline q(s) through waypoints [n, 12], s = cumulative chord length [rad].

    Args:
        q: [n, 12] waypoints (n >= 2, consecutive ones distinct).
        gridpoints_per_interval: TOPPRA gridpoints per waypoint interval.
        min_gridpoints: fewest gridpoints in all.

    The spline is not-a-knot (with 2 or 3 waypoints: the exact line or parabola).
    """

    def __init__(self, q: np.ndarray, gridpoints_per_interval: int = 2, min_gridpoints: int = 20):
        super().__init__()
        self.q = np.asarray(q, float)  # [n, 12]
        chords = np.linalg.norm(np.diff(self.q, axis=0), axis=1)
        self.knots = np.concatenate([[0.0], np.cumsum(chords)])  # [n]
        self._spline = CubicSpline(self.knots, self.q, bc_type="not-a-knot")
        self.gridpoints = self._make_gridpoints(int(gridpoints_per_interval), int(min_gridpoints))
        # the spline interval of every TOPPRA stage (gridpoints subdivide the intervals)
        self.stage_interval = np.clip(np.searchsorted(self.knots, self.gridpoints[:-1], side="right") - 1,
                                      0, len(self.knots) - 2)
        self.coefficients = np.ascontiguousarray(self._spline.c)  # [4, n-1, 12]

    def _make_gridpoints(self, per: int, n_min: int) -> np.ndarray:
        n_int = len(self.knots) - 1
        per = max(per, int(np.ceil(n_min / n_int)))
        theta = np.arange(per) / per
        g = (self.knots[:-1, None] + np.diff(self.knots)[:, None] * theta[None]).ravel()
        return np.concatenate([g, self.knots[-1:]])

    # ---- AbstractGeometricPath -------------------------------------------------
    def __call__(self, s, order: int = 0):
        if order not in (0, 1, 2):
            raise ValueError(f"order must be 0, 1 or 2. Got {order}")
        scalar = np.ndim(s) == 0
        out = spline_eval(self.coefficients, self.knots, np.atleast_1d(np.asarray(s, dtype=float)), order)
        return out[0] if scalar else out

    @property
    def dof(self) -> int:
        return self.q.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([0.0, self.knots[-1]])

    @property
    def waypoints(self):
        return self.knots, self.q

    # ---- helpers -----------------------------------------------------------------
    @property
    def length(self) -> float:
        """Chord length of the segment [rad]."""
        return float(self.knots[-1])

    def d1(self, s: np.ndarray) -> np.ndarray:
        """[M, 12] dq/ds."""
        return spline_eval(self.coefficients, self.knots, np.asarray(s, dtype=float), 1)

    def d2(self, s: np.ndarray) -> np.ndarray:
        """[M, 12] d2q/ds2."""
        return spline_eval(self.coefficients, self.knots, np.asarray(s, dtype=float), 2)

    def linear(self, s: np.ndarray) -> np.ndarray:
        """[M, 12] the piecewise-linear input path at the same chord-length parameter."""
        i = np.clip(np.searchsorted(self.knots, s, side="right") - 1, 0, len(self.knots) - 2)
        w = (s - self.knots[i]) / (self.knots[i + 1] - self.knots[i])
        return self.q[i] + w[:, None] * (self.q[i + 1] - self.q[i])

    def deviation(self) -> np.ndarray:
        """[n-1] largest joint deviation [rad] of the spline from the linear path per interval.

        Measured against the linear path at the same parameter: an upper bound of the
        distance to the polyline.
        """
        theta = np.linspace(0.0, 1.0, DEVIATION_SAMPLES + 2)[1:-1]
        s = (self.knots[:-1, None] + np.diff(self.knots)[:, None] * theta[None]).ravel()
        dev = np.abs(self(s) - self.linear(s)).max(axis=1)
        return dev.reshape(len(self.knots) - 1, DEVIATION_SAMPLES).max(axis=1)


def densify(q: np.ndarray, intervals: np.ndarray) -> np.ndarray:
    """Insert the midpoint of each flagged waypoint interval (and of its neighbours).

    Args:
        q: [n, 12] waypoints; intervals: [n-1] bool, the intervals to split.
    Returns:
        [n + k, 12] waypoints on the same piecewise-linear path.
    """
    flag = intervals.copy()
    flag[1:] |= intervals[:-1]
    flag[:-1] |= intervals[1:]
    out = [q[:1]]
    for i in range(len(q) - 1):
        if flag[i]:
            out.append(0.5 * (q[i:i + 1] + q[i + 1:i + 2]))
        out.append(q[i + 1:i + 2])
    return np.concatenate(out)
