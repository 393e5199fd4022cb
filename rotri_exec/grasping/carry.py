"""Objects carried on a held object: what rests on its top face rides along.

When a gripper grasps an object (the *carrier*), every free object resting on the
carrier's top face rides with it: its pose relative to the carrier is fixed at the grasp
and it follows the carrier until no gripper holds the carrier any more, or until the
carrier's top face tilts beyond ``tilt_limit`` from the vertical (it falls off; the checker
then keeps it where it was at that step, since where it lands is not known).
Stacks are followed: what rests on a carried object is carried by the same carrier.

*Resting on the top face*: the top face is the carrier's face whose outward normal ``n`` is
closest to world up (and within ``tilt_limit`` of it); the object's signed distance to the
carrier is within ``contact_tol`` (plus ``NUMERIC_SLACK``) in magnitude, and the whole
object lies above the plane of that face (its lowest point along ``n`` is at least the face
height minus the same tolerance). An object touching the carrier's side is not carried.
"""

from __future__ import annotations

import coal
import numpy as np

from rotri_exec.geometry.convert import coal_shape
from rotri_exec.geometry.convert import transform as tf
from rotri_exec.types import Shape

UP = np.array([0.0, 0.0, 1.0])
NUMERIC_SLACK = 1e-6  # [m] GJK precision: a rest gap equal to contact_tol still counts


def top_face(shape: Shape, P: np.ndarray) -> tuple[np.ndarray, float]:
    """(outward normal of the top face in the object frame [3], its height above the centre [m])."""
    R = P[:3, :3]
    if shape.type == "box":
        i = int(np.argmax(np.abs(R[2])))  # local axis most aligned with world z
        n = np.zeros(3)
        n[i] = np.sign(R[2, i]) or 1.0
        return n, 0.5 * float(shape.size[i])
    if shape.type == "cylinder":
        r, length = shape.size
        if abs(R[2, 2]) >= np.sqrt(0.5):  # standing: the cap
            return np.array([0.0, 0.0, np.sign(R[2, 2]) or 1.0]), 0.5 * length
        up = R.T @ UP  # lying: the top line of the curved side
        up[2] = 0.0
        return up / np.linalg.norm(up), float(r)
    return R.T @ UP, float(shape.size[0])


def lowest_along(shape: Shape, P: np.ndarray, n: np.ndarray) -> float:
    """min over the object's points x of x . n, for a world unit vector n."""
    R, c = P[:3, :3], P[:3, 3]
    ln = R.T @ n  # n in the object frame
    if shape.type == "box":
        return float(c @ n - 0.5 * np.abs(ln) @ np.asarray(shape.size, float))
    if shape.type == "cylinder":
        r, length = shape.size
        return float(c @ n - 0.5 * length * abs(ln[2]) - r * np.sqrt(max(0.0, 1.0 - ln[2] ** 2)))
    return float(c @ n - shape.size[0])


def tilt_of(R: np.ndarray, n_local: np.ndarray) -> np.ndarray:
    """Angle [rad] between world up and a body-fixed direction n_local, for rotations R [..., 3, 3]."""
    z = np.clip((R @ n_local)[..., 2], -1.0, 1.0)
    return np.arccos(z)


def signed_distance(a: Shape, Pa: np.ndarray, b: Shape, Pb: np.ndarray) -> float:
    req = coal.DistanceRequest()
    req.gjk_tolerance = 1e-10
    req.epa_tolerance = 1e-10
    return float(coal.distance(coal_shape(a), tf(Pa), coal_shape(b), tf(Pb), req, coal.DistanceResult()))


def rests_on(top: Shape, P_top: np.ndarray, obj: Shape, P_obj: np.ndarray, contact_tol: float,
             tilt_limit: float) -> np.ndarray | None:
    """The top face normal of ``top`` in its frame [3] when ``obj`` rests on that face, else None."""
    n_local, h = top_face(top, P_top)
    if tilt_of(P_top[:3, :3], n_local) > tilt_limit:
        return None
    tol = contact_tol + NUMERIC_SLACK
    if abs(signed_distance(top, P_top, obj, P_obj)) > tol:
        return None
    n = P_top[:3, :3] @ n_local
    if lowest_along(obj, P_obj, n) < P_top[:3, 3] @ n + h - tol:
        return None
    return n_local


def riders(carrier: int, shapes: list, poses: np.ndarray, candidates: set[int], contact_tol: float,
           tilt_limit: float, supports: list[int] | None = None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Objects carried by object ``carrier`` (directly or stacked), among ``candidates``.

    Args:
        shapes: :class:`Shape` per object; poses: [N, 4, 4] world poses now.
        supports: the objects moving with the carrier that others may rest on (default: the
            carrier alone; a multi-part body: all its parts).
    Returns:
        ``{index: (T_carrier_obj [4, 4], n [3])}`` with n the normal of the supporting face
        in the carrier's frame (its tilt decides when the object falls off).
    """
    out: dict = {}
    inv = np.linalg.inv(poses[carrier])
    frontier = list(supports) if supports is not None else [carrier]
    left = set(candidates) - {carrier} - set(frontier)
    while frontier and left:
        s = frontier.pop()
        for j in sorted(left):
            n = rests_on(shapes[s], poses[s], shapes[j], poses[j], contact_tol, tilt_limit)
            if n is not None:
                n_carrier = inv[:3, :3] @ (poses[s][:3, :3] @ n)
                out[j] = (inv @ poses[j], n_carrier)
                frontier.append(j)
        left -= set(out)
    return out
