"""Release support: a gripper must not let go of an object in mid-air.

When a gripper opens on the object it holds (a ``release`` of the grasp schedule, or the hands
of a squeeze parting: its ``slip``) and the
other gripper does not hold that object, the object must rest on something at that step:
its gap to the nearest support -- the table top (the height of its lowest point above it)
or any other scene object (signed distance, Coal) -- is at most
``CheckConfig.release_drop``. Otherwise it would fall that far (or, over an edge, farther)
the moment the fingers open: a dropped part on a real cell, and in a handover the item
lost because the receiving hand missed it. A support is the table or an object *below* the
released one, under its centre and the middle of its footprint (:func:`is_below`). A wall or a
cabinet side beside the object within 3 cm does not hold it up, nor an edge it overhangs with its
centre beyond it, nor a narrow bar such as a drawer's handle: counting any surface within the gap
would pass an item let go beside a cabinet, which the world drops 13-16 cm onto the table.
Geometry the check cannot tell (a ledge under an overhang) stays permissive, since the
nearest object below is taken at its signed distance. A part of a multi-part body
(``Scene.attached``) is let go with its whole body: the gap is the smallest of its parts'
(a drawer let go by its handle rests on its floor). What rides on the released
object (its carried riders) and the body's own parts are not supports; with no table and no other object there is
nothing to measure against and the release is not checked (counted in ``unchecked``).

``worst`` is ``release_drop - gap`` of the worst release [m] (positive: supported); values
are NaN except at release steps. A trajectory without a release passes with ``worst`` None.
``details["handovers"]`` lists the releases into the other gripper's hold, each with the step
at which that hold began in this trajectory (``received_at``; None: held from the start, i.e.
measured before the motion): the executor lets go only into a measured hold
(``ExecutorConfig.confirm_handover``).
"""

from __future__ import annotations

import time

import numpy as np

from rotri_exec.grasping.carry import UP, lowest_along, signed_distance
from rotri_exec.types import ARMS, Shape

from .config import CheckConfig
from .context import CheckContext
from .report import CheckReport

PROBE = 0.002  # [m] height of the columns that look for what is under the released object
FOOTPRINT = 0.5  # the support must lie under the centre and under these fractions of the half-extents
EX, EY = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


def is_below(a, Pa: np.ndarray, b, Pb: np.ndarray, gap: float, probe: float = PROBE,
             footprint: float = FOOTPRINT) -> bool:
    """Object ``b`` holds object ``a`` up at about the signed distance ``gap``: ``b`` is under
    ``a``'s centre and under the four points ``footprint`` of the way out to the corners of ``a``'s
    horizontal extent. At each, a 2 mm column from where ``a``'s lowest point comes down by ``gap``
    (above it for an object already sunk into ``b``) down ``probe`` presses into ``b`` by more than a
    quarter of ``probe``. A wall beside ``a`` is not under it; an edge that ``a`` overhangs with its
    centre beyond it does not hold it (it tips off), and neither does a narrow bar under it (a
    drawer's handle 2 cm under an item: the world dropped the item 10 cm past it). Strict where
    the surface under ``a`` lies lower than the nearest point (a tilted support): such a release is
    refused, not let through."""
    z = lowest_along(a, Pa, UP) - gap - 0.5 * probe
    hx = 0.5 * (-lowest_along(a, Pa, -EX) - lowest_along(a, Pa, EX))
    hy = 0.5 * (-lowest_along(a, Pa, -EY) - lowest_along(a, Pa, EY))
    column = Shape("box", (0.002, 0.002, probe))
    P = np.eye(4)
    for dx, dy in ((0, 0), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        P[:3, 3] = [Pa[0, 3] + dx * footprint * hx, Pa[1, 3] + dy * footprint * hy, z]
        if not signed_distance(column, P, b, Pb) < -0.25 * probe:
            return False
    return True


def support_gap(k: int, shapes: list, poses: np.ndarray, table_z: float,
                exclude: frozenset = frozenset()) -> tuple[float, str | int]:
    """(gap [m], support) of object ``k`` to the nearest support below it: ``"table"`` (its top at
    ``table_z``; not finite: no table) or the index of another object not in ``exclude`` that lies
    below it (:func:`is_below`). ``shapes``: :class:`Shape` per object, ``poses`` [N, 4, 4].
    ``(inf, "")`` when there is nothing to rest on."""
    best, name = np.inf, ""
    if np.isfinite(table_z):
        best, name = lowest_along(shapes[k], poses[k], UP) - table_z, "table"
    for j in range(len(shapes)):
        if j != k and j not in exclude:
            d = signed_distance(shapes[k], poses[k], shapes[j], poses[j])
            if d < best and is_below(shapes[k], poses[k], shapes[j], poses[j], d):
                best, name = d, j
    return float(best), name


class ReleaseSupportCheck:
    """Each release of an object that no other gripper holds: gap to its nearest support."""

    name = "release_support"

    def __init__(self, config: CheckConfig):
        self.cfg = config

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.schedule``, ``ctx.scene`` and ``ctx.table_z`` (not finite: no table)."""
        t0 = time.perf_counter()
        schedule, scene, table_z = ctx.schedule, ctx.scene, float(ctx.table_z)
        T = 0 if schedule is None else len(schedule)
        values = np.full(T, np.nan)
        worst, where, details = None, {}, {"releases": 0, "unchecked": 0, "handovers": []}
        measure = np.isfinite(self.cfg.release_drop)  # inf: releases are not measured (handovers still listed)
        if schedule is not None and scene is not None and schedule.names:
            shapes = [scene.object(n).shape for n in schedule.names]
            grasps = [(int(e["step"]), e["arm"], e["object"]) for e in schedule.events
                      if e["event"] == "grasp" and e["arm"] is not None]
            for e in schedule.events:
                # a gripper opening, or the hands of a squeeze parting (one let-go of the body)
                let_go = e["event"] == "release" or (e["event"] == "slip" and e["arm"] == ARMS[0])
                if not let_go or e["arm"] is None:
                    continue
                t, a = int(e["step"]), ARMS.index(e["arm"])
                k = schedule.names.index(e["object"])
                details["releases"] += 1
                if schedule.held[t, 1 - a] == k:  # the other hand holds it: a handover
                    # the step the other hand's hold began: its latest grasp up to this step (at this
                    # very step too: a grasp and a release at one step), None when held from the start
                    began = [g for g, arm, obj in grasps if g <= t and arm == ARMS[1 - a] and obj == e["object"]]
                    details["handovers"].append({"step": t, "arm": e["arm"], "object": e["object"],
                                                 "received_at": max(began, default=None)})
                    continue
                if not measure:
                    continue
                riders = frozenset(np.flatnonzero(schedule.carrier[max(t - 1, 0)] == k).tolist())
                body = [k, *sorted(schedule.names.index(m) for m in scene.rigid_group(e["object"]))]
                exclude = riders | frozenset(body)
                gap, sup = min((support_gap(m, shapes, schedule.object_poses[t], table_z, exclude)
                                for m in body), key=lambda gs: gs[0])
                if not np.isfinite(gap):  # no table, nothing else: nothing to measure against
                    details["unchecked"] += 1
                    continue
                m = self.cfg.release_drop - gap
                values[t] = m if np.isnan(values[t]) else min(values[t], m)
                if worst is None or m < worst:
                    worst = float(m)
                    where = {"step": t, "arm": e["arm"], "object": e["object"]}
                    details.update(drop_height=float(gap),
                                   support=sup if isinstance(sup, str) else schedule.names[sup])
        passed = worst is None or worst >= 0.0
        return CheckReport(self.name, passed, worst, "m", where, 0.0, values, details,
                           time_ms=1e3 * (time.perf_counter() - t0))
