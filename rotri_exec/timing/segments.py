"""Split a joint path into motion segments between stops, and the gripper events at them.

The robot stops (zero velocity) where a gripper opens or closes and the gripper acts only
at rest: for an event at waypoint k (gripper[k] differs from gripper[k-1]) the arm moves
to q[k] with the old openness, stops, the gripper moves to gripper[k] during a dwell, and
the next segment starts from rest. The robot also stops at sharp corners, which a spline
through the waypoints would round off. Near-duplicate waypoints are merged first (they
give TOPPRA a zero-length chord and break the spline).
"""

from __future__ import annotations

import enum
import itertools
from dataclasses import dataclass

import numpy as np

from rotri_exec.timing.config import TimingConfig


class StopReason(str, enum.Enum):
    GRIPPER = "gripper"  # a gripper opens or closes here
    CORNER = "corner"  # the path turns more than the corner angle here
    END = "end"  # last waypoint


@dataclass(frozen=True)
class Segment:
    """A motion from rest (or the start velocity) to rest between two stops.

    Attributes:
        first, last: waypoint indices of the input path at its ends.
        q: [n, 12] its waypoints after merging near-duplicates (n = 1: no motion).
        gripper: [2] openness during the motion (left, right).
        stop: why the robot stops at its end.
        gripper_after: [2] openness commanded at rest at its end (== gripper unless an event).
        dwell: time at rest at its end [s] (0 unless a gripper event).
        merged: waypoints dropped as near-duplicates.
    """

    first: int
    last: int
    q: np.ndarray
    gripper: np.ndarray
    stop: StopReason
    gripper_after: np.ndarray
    dwell: float
    merged: int

    @property
    def moves(self) -> bool:
        return len(self.q) >= 2


def merge_duplicates(q: np.ndarray, tol: float) -> np.ndarray:
    """Indices of the waypoints kept: a waypoint within ``tol`` (inf-norm) of the last kept
    one is dropped; the last waypoint is always kept (it replaces its near-duplicate)."""
    if len(q) < 2 or np.all(np.abs(np.diff(q, axis=0)).max(axis=1) > tol):
        return np.arange(len(q))  # nothing to merge (the common case)
    keep = [0]
    for i in range(1, len(q)):
        if np.abs(q[i] - q[keep[-1]]).max() > tol:
            keep.append(i)
        elif i == len(q) - 1:
            keep[-1] = i if len(keep) > 1 else keep[-1]
    return np.array(keep, dtype=int)


def corner_indices(q: np.ndarray, angle: float) -> np.ndarray:
    """Interior waypoint indices where the path turns by more than ``angle`` [rad]."""
    if len(q) < 3:
        return np.zeros(0, dtype=int)
    d = np.diff(q, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    cos = np.clip(np.sum(d[:-1] * d[1:], axis=1), -1.0, 1.0)
    return np.nonzero(np.arccos(cos) > angle)[0] + 1


def gripper_events(gripper: np.ndarray, tol: float) -> np.ndarray:
    """Waypoint indices k >= 1 where any gripper's openness changes from k-1."""
    if len(gripper) < 2:
        return np.zeros(0, dtype=int)
    return np.nonzero(np.abs(np.diff(gripper, axis=0)).max(axis=1) > tol)[0] + 1


def split_segments(q: np.ndarray, gripper: np.ndarray, cfg: TimingConfig) -> list[Segment]:
    """Segments of a path q [T, 12] with gripper openness [T, 2], in order."""
    T = len(q)
    events = set(gripper_events(gripper, cfg.gripper_tolerance).tolist())
    bounds = [0] + sorted(events) + [T - 1]
    bounds = sorted(set(bounds))
    if len(bounds) == 1:  # a single waypoint
        bounds = [0, 0]
    segments: list[Segment] = []
    q_end = q[0]  # where the previous segment left the robot
    for a, b in itertools.pairwise(bounds):
        idx = np.arange(a, b + 1)
        pts = q[a:b + 1].copy()
        pts[0] = q_end  # the robot is here: merge against it, so that errors never add up
        kept = merge_duplicates(pts, cfg.merge_tolerance)
        keep, pts = idx[kept], pts[kept]
        merged = len(idx) - len(keep)
        # sharp corners split the piece further (the corner itself is a waypoint kept)
        cuts = [0, *corner_indices(pts, cfg.corner_angle).tolist(), len(keep) - 1]
        for ci, (u, v) in enumerate(itertools.pairwise(cuts)):
            last_piece = ci == len(cuts) - 2
            sub, qs = keep[u:v + 1], pts[u:v + 1]
            q_end = qs[-1]
            g_now = gripper[a].astype(float)
            if last_piece and b in events:
                g_after = gripper[b].astype(float)
                delta = float(np.abs(g_after - g_now).max())
                dwell = max(cfg.gripper_settle, delta * cfg.gripper_dwell)
                stop = StopReason.GRIPPER
            else:
                g_after, dwell = g_now, 0.0
                stop = StopReason.END if (last_piece and b == T - 1) else StopReason.CORNER
            segments.append(Segment(int(sub[0]), int(sub[-1]), qs, g_now, stop,
                                    g_after, dwell, merged if ci == 0 else 0))
    return segments
