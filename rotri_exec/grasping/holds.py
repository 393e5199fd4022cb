"""The hold rules: when a hand (or both) holds an object, decided from one geometry.

Two kinds of hold, each a pure function of the TCP placements, the gripper openings and the
objects' shapes and placements, asked by every part of the project (the checker's grasp schedule,
and through it the projection and the planner; the kinematic task worlds; the kinematic backend):

* a **pinch**: a gripper closes with the object between its finger pads (the object reaches into
  the pad region, :data:`PAD_REGION_CENTER` / :data:`PAD_REGION_HALF` in the TCP frame, to within
  ``pad_slack``) and the fingers grip it: along the closing axis it lies between the open fingers
  (the opening before the close plus ``finger_slack``) with its surface facing the pads where they
  meet it (:func:`grip_width`). Of several candidates the one reaching deepest into the pads is held.
* a **squeeze**: the fingertips of both hands press one object from opposite sides (a ball too wide
  for either gripper lifted between two hands). Each hand's press is the depth of its deepest
  fingertip in the object (negative: a gap); the object is squeezed when the hands' tool axes face
  each other through it (within ``facing_tol``), the line between the TCPs passes within
  ``align_tol`` of its centre and the total press is between -2 ``touch_tol`` (both touch, to a
  tolerance) and ``press_max`` (deeper, it squirts out). The gripper state does not matter (closed fingers press
  with their tips, open ones with both tips). A squeeze is kept while the total press stays within
  [-``slip_tol``, ``press_max``].

Fingers (robots/xarm6_description.py): the pads are 86 mm apart when open, 20 mm wide, from 0.10 to
0.18 m along the flange z; the TCP sits at 0.172 m, the fingertips 8 mm beyond it.
"""

from __future__ import annotations

from dataclasses import dataclass

import coal
import numpy as np

from rotri_exec.geometry.convert import transform
from rotri_exec.model import GRIPPER_MAX_OPENING
from rotri_exec.types import Shape
from rotri_exec.validation import require

from .fingers import line_interval

# Region between the finger pads in the TCP frame.
PAD_REGION_CENTER = np.array([0.0, 0.0, -0.032])
PAD_REGION_HALF = np.array([0.01, 0.043, 0.04])
FINGERTIP = 0.008  # [m] fingertips beyond the TCP along the tool axis (z)
_PAD_REGION = coal.Box(*(2.0 * PAD_REGION_HALF))


@dataclass(frozen=True)
class HoldConfig:
    """Tolerances of the hold rules (metres, radians; gripper openness 1 open, 0 closed).

    Attributes:
        closed_below: a gripper whose openness falls below this has closed.
        pad_slack: an object within this distance of the pad region is between the pads.
        finger_slack: how much wider than the opening an object may be and still fit.
        touch_tol: a fingertip within this distance of an object touches it (squeeze onset: the
            total press of the two hands at least -2 ``touch_tol``).
        press_max: the largest total press of a squeeze (deeper, the object squirts out).
        slip_tol: how far a squeeze's hands may part from touching before the object slips.
        align_tol: largest distance of a squeezed object's centre from the TCP-TCP line.
        facing_tol: largest angle between a squeezing hand's tool axis and the line to the other.
        grip_cone: largest angle between the closing axis and the object's surface where the pads
            meet it (beyond it the pads push the object out instead of gripping it).
        settle_tol: along a motion, a squeeze begins where the hands have stopped pressing in:
            from there on the total press grows by no more than this [m].
        pinch_min_width: read from contacts, a pinch needs the fingers stopped at least this far
            apart [m] (something between them; closed fingertips pressing a ball pinch nothing).
    """

    closed_below: float = 0.5
    pad_slack: float = 0.005
    finger_slack: float = 0.004
    touch_tol: float = 0.002
    press_max: float = 0.020
    slip_tol: float = 0.004
    align_tol: float = 0.01
    facing_tol: float = 0.3
    grip_cone: float = float(np.pi / 4)
    settle_tol: float = 0.0005
    pinch_min_width: float = 0.002

    def __post_init__(self):
        require(self, positive=("closed_below", "press_max", "slip_tol", "align_tol", "facing_tol", "grip_cone"),
                non_negative=("pad_slack", "finger_slack", "touch_tol", "settle_tol", "pinch_min_width"))


def opening_of(openness: float) -> float:
    """Distance [m] between the fingers at a gripper openness in [0, 1]."""
    return float(np.clip(openness, 0.0, 1.0)) * GRIPPER_MAX_OPENING


def pad_region_placement(tcp: np.ndarray) -> np.ndarray:
    """World placement [4, 4] of the pad region of a TCP [4, 4]."""
    T = np.array(tcp, float, copy=True)
    T[:3, 3] = tcp[:3, :3] @ PAD_REGION_CENTER + tcp[:3, 3]
    return T


def _pad_distance(region: coal.Transform3s, geom, pose: np.ndarray) -> float:
    return float(coal.distance(_PAD_REGION, region, geom, transform(pose), coal.DistanceRequest(),
                               coal.DistanceResult()))


def surface_normal(shape: Shape, pose: np.ndarray, p: np.ndarray, h: float = 1e-5) -> np.ndarray:
    """Outward unit normal [3] of the object's surface near ``p`` (the gradient of its depth)."""
    probes = p + h * np.concatenate([-np.eye(3), np.eye(3)])
    d = point_depths(shape, pose, probes)
    grad = d[:3] - d[3:]
    n = float(np.linalg.norm(grad))
    return grad / n if n > 0 else grad


def grip_width(shape: Shape, pose: np.ndarray, tcp: np.ndarray, opening: float, cfg: HoldConfig,
               first: bool = False) -> float | None:
    """Width [m] of the object where the closing fingers grip it, or None where they cannot.

    On some line along the closing axis (TCP y) through the pad region, the object's crossing lies
    between the open fingers (within ``opening / 2 + finger_slack`` of the TCP's axis) and the
    surface at both ends of it faces the pads (its normal within ``grip_cone`` of the closing axis),
    so the pads squeeze it rather than push it away. The width is that crossing's (the narrowest;
    ``first``: the first found, when only whether the fingers grip matters).
    """
    y = tcp[:3, 1]
    half = 0.5 * opening + cfg.finger_slack
    cos = np.cos(cfg.grip_cone)
    z_lo = PAD_REGION_CENTER[2] - PAD_REGION_HALF[2]
    z_hi = PAD_REGION_CENTER[2] + PAD_REGION_HALF[2]
    best = None
    for x in (-0.8 * PAD_REGION_HALF[0], 0.0, 0.8 * PAD_REGION_HALF[0]):
        for z in np.linspace(z_lo, z_hi, 9):
            o = tcp[:3, :3] @ np.array([x, 0.0, z]) + tcp[:3, 3]
            iv = line_interval(shape, pose, o, y)
            if iv is None or iv[0] < -half or iv[1] > half or iv[1] - iv[0] < 1e-6:
                continue
            w = float(iv[1] - iv[0])
            if best is not None and w >= best:
                continue
            n0 = surface_normal(shape, pose, o + iv[0] * y)
            n1 = surface_normal(shape, pose, o + iv[1] * y)
            if -(n0 @ y) >= cos and n1 @ y >= cos:
                if first:
                    return w
                best = w
    return best


def pinch(tcp: np.ndarray, opening: float, shapes: list[Shape], geoms: list, poses: np.ndarray,
          cfg: HoldConfig = HoldConfig()) -> int:
    """Index of the object a gripper closing at ``tcp`` [4, 4] from ``opening`` [m] pinches, or -1:
    of the objects within ``pad_slack`` of the pad region that the fingers grip (:func:`grip_width`), the
    one reaching deepest into it.

    Args:
        shapes: the objects' :class:`Shape`; geoms: their coal geometries (same order);
        poses: [N, 4, 4] their world placements.
    """
    region = transform(pad_region_placement(tcp))
    best, best_d = -1, np.inf
    for k, (shape, geom, P) in enumerate(zip(shapes, geoms, poses)):
        d = _pad_distance(region, geom, P)
        if d <= cfg.pad_slack and d < best_d and grip_width(shape, P, tcp, opening, cfg, first=True) is not None:
            best, best_d = k, d
    return best


def between_pads(tcp: np.ndarray, geoms: list, poses: np.ndarray, slack: float) -> int:
    """Index of the object reaching deepest into the pad region of ``tcp`` (within ``slack``), or -1
    (whatever its width: what the open fingers are around, for the allowed touches)."""
    region = transform(pad_region_placement(tcp))
    best, best_d = -1, np.inf
    for k, (geom, P) in enumerate(zip(geoms, poses)):
        d = _pad_distance(region, geom, P)
        if d <= slack and d < best_d:
            best, best_d = k, d
    return best




def point_depths(shape: Shape, pose: np.ndarray, p: np.ndarray) -> np.ndarray:
    """How deep [m] each point ``p`` [..., 3] lies inside the object (negative: its distance outside)."""
    local = (np.asarray(p, float) - pose[:3, 3]) @ pose[:3, :3]
    if shape.type == "sphere":
        return shape.size[0] - np.linalg.norm(local, axis=-1)
    if shape.type == "box":
        q = np.abs(local) - 0.5 * np.asarray(shape.size, float)
    else:
        r, length = shape.size
        q = np.stack([np.linalg.norm(local[..., :2], axis=-1) - r, np.abs(local[..., 2]) - 0.5 * length], -1)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    return np.where(outside > 0, -outside, -np.max(q, axis=-1))


def _squeeze_rows(tcp: np.ndarray, openings: np.ndarray, shape: Shape, pose: np.ndarray,
                  cfg: HoldConfig) -> tuple[np.ndarray, np.ndarray]:
    """(press [n, 2], aligned [n]) of the two hands at n steps (``tcp``: [n, 2, 4, 4], ``openings``:
    [n, 2] m): each hand's deepest fingertip depth in the object, and whether the hands face each
    other through its centre."""
    a, b = tcp[:, 0, :3, 3], tcp[:, 1, :3, 3]
    axis = b - a
    n = np.linalg.norm(axis, axis=-1)
    u = axis / np.maximum(n, 1e-12)[:, None]
    c = pose[:3, 3]
    along = np.einsum("nk,nk->n", c - a, u)
    off = np.linalg.norm(c - (a + np.clip(along, 0.0, n)[:, None] * u), axis=-1)
    cos = np.cos(cfg.facing_tol)
    aligned = ((n >= 1e-9) & (along > 0.0) & (along < n) & (off <= cfg.align_tol)
               & (np.einsum("nk,nk->n", tcp[:, 0, :3, 2], u) >= cos)
               & (np.einsum("nk,nk->n", tcp[:, 1, :3, 2], -u) >= cos))
    tip = tcp[:, :, :3, 3] + FINGERTIP * tcp[:, :, :3, 2]  # [n, 2, 3]
    off_tip = 0.5 * np.asarray(openings, float)[..., None] * tcp[:, :, :3, 1]
    tips = np.stack([tip + off_tip, tip - off_tip], axis=2)  # [n, 2 hands, 2 tips, 3]
    return point_depths(shape, pose, tips).max(axis=2), aligned


def squeeze_totals(tcp: np.ndarray, openings: np.ndarray, shape: Shape, pose: np.ndarray,
                   cfg: HoldConfig = HoldConfig()) -> np.ndarray:
    """[n] the total press of :func:`squeeze_of` at each of n steps (``tcp``: [n, 2, 4, 4],
    ``openings``: [n, 2] m) where the squeeze rule holds (:meth:`Squeeze.holds`), -inf elsewhere."""
    press, aligned = _squeeze_rows(tcp, openings, shape, pose, cfg)
    total = press.sum(axis=1)
    ok = aligned & (total >= -2.0 * cfg.touch_tol) & (total <= cfg.press_max)
    return np.where(ok, total, -np.inf)






@dataclass(frozen=True)
class Squeeze:
    """How two hands press one object: each hand's press [m] and whether they face through it."""

    press: tuple[float, float]  # (left, right) fingertip depth in the object (negative: a gap)
    aligned: bool  # facing each other through the object's centre

    @property
    def total(self) -> float:
        return self.press[0] + self.press[1]

    def holds(self, cfg: HoldConfig) -> bool:
        """Onset: the hands, facing each other through the object, press it between them (the total
        press within [-2 ``touch_tol``, ``press_max``]). The total decides, not each hand's: a hand
        that presses deeper pushes the object onto the other (the kinematic worlds leave it where it
        is; physics would move it)."""
        return self.aligned and -2.0 * cfg.touch_tol <= self.total <= cfg.press_max

    def keeps(self, cfg: HoldConfig) -> bool:
        """An established squeeze continues: the hands have not parted (slip) nor pressed it out.

        The total press decides, not each hand's: a held object follows the left TCP (one
        convention for every user), while the real one stays between the hands."""
        return -cfg.slip_tol <= self.total <= cfg.press_max


def squeeze_of(tcp: np.ndarray, openings: tuple[float, float], shape: Shape, pose: np.ndarray,
               cfg: HoldConfig = HoldConfig()) -> Squeeze:
    """The squeeze of the object by the two hands (``tcp``: [2, 4, 4], left first)."""
    press, aligned = _squeeze_rows(np.asarray(tcp, float)[None], np.asarray(openings, float)[None], shape, pose, cfg)
    return Squeeze((float(press[0, 0]), float(press[0, 1])), bool(aligned[0]))


def squeezed(tcp: np.ndarray, openings: tuple[float, float], shapes: list[Shape], poses: np.ndarray,
             cfg: HoldConfig = HoldConfig()) -> int:
    """Index of the object both hands squeeze (onset, :meth:`Squeeze.holds`), or -1."""
    best, best_press = -1, -np.inf
    for k, (shape, P) in enumerate(zip(shapes, poses)):
        sq = squeeze_of(tcp, openings, shape, P, cfg)
        if sq.holds(cfg) and sq.total > best_press:
            best, best_press = k, sq.total
    return best


def held_from_contacts(pads: list, hands: dict[str, dict[str, np.ndarray]], supported: set[str] = frozenset(),
                       openings=None, cfg: HoldConfig = HoldConfig()) -> list[str | None]:
    """What each arm holds, read from measured contacts (a physics engine's, a robot's sensors):
    the same two kinds of hold as the geometric rules above.

    Args:
        pads: per arm, per finger pad, the objects that pad presses across the closing axis
            (its contact normal within ``grip_cone`` of the TCP's y axis): ``[[set, set], [set, set]]``.
        hands: object -> arm -> the direction from the object to where that arm's gripper presses
            it (a sum of contact normals; any length).
        supported: objects touched by anything that is not a gripper (the table, another body):
            pressed there, an object rests; the hands squeeze it once they carry it alone.
        openings: [2] measured distance [m] between each gripper's fingers (None: not measured); a
            gripper closer than ``pinch_min_width`` pinches nothing.
    Returns:
        ``[left, right]``: a pinch (both pads of that gripper press the object) first, else a squeeze
        (the grippers of both arms press an object neither pinches from opposite sides, their
        directions within ``facing_tol`` of opposite, and nothing else touches it), else None.
    """
    pinched = []
    for a in range(2):
        apart = openings is None or openings[a] >= cfg.pinch_min_width
        pinched.append(sorted(pads[a][0] & pads[a][1]) if apart else [])
    squeeze = []
    for name, per_arm in sorted(hands.items()):
        if len(per_arm) < 2 or name in supported or any(name in p for p in pinched):
            continue
        u, v = (per_arm[arm] / max(float(np.linalg.norm(per_arm[arm])), 1e-12) for arm in ("left", "right"))
        if float(u @ v) <= -np.cos(cfg.facing_tol):
            squeeze.append(name)
    return [(pinched[a] or squeeze or [None])[0] for a in range(2)]
