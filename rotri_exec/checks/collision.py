"""Swept collision check along a joint trajectory, with held objects and pair groups."""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from rotri_exec.types import JointTrajectory

from .config import CheckConfig
from .geometry import GROUP_ID, GROUPS
from .grasp import GraspSchedule
from .report import CheckReport
from .sweep import arm_motion_bounds, subdivide, substep_counts
from .world import CollisionWorld

log = logging.getLogger(__name__)
SUPPORT = GROUP_ID["held_support"]
APPROACH = GROUP_ID["grasp_approach"]
START = GROUP_ID["start_contact"]


class CollisionCheck:
    """Minimum signed distance [m] over every checked configuration (positive = free).

    Segments are subdivided so that no point moves more than ``resolution`` between checked
    configurations (:mod:`.sweep`). Reports the worst pair, step and sub-step, the per-group
    worst (self_left, self_right, inter_arm, table, object, held, held_support, grasp_approach;
    the last two are allowed touches down to ``contact_tol`` / ``grasp_approach_depth``; start_contact:
    the pairs the trajectory starts in collision with, down to ``start_contact_depth``, which may
    stay in contact no deeper than at the start plus ``contact_tol``), the penetration depth
    when colliding and a certified lower bound of the distance between checked configurations.
    """

    name = "collision"

    def __init__(self, world: CollisionWorld, config: CheckConfig):
        self.world = world
        self.cfg = config

    def _layouts(self, schedule: GraspSchedule | None, T: int):
        """Per step: layout id, and the layouts (one per run of constant holding)."""
        if schedule is None or not schedule.names:
            return np.zeros(T, np.int64), [self.world.layout()]
        ids = np.zeros(T, np.int64)
        layouts = []
        names = schedule.names
        for k, (first, last, _phase, _held) in enumerate(schedule.intervals(carried=True)):
            held = schedule.held_at(first)
            free = {n: schedule.object_poses[first, i] for i, n in enumerate(names)}
            layouts.append(self.world.layout(held, free, schedule.carried_at(first), schedule.approaching_at(first)))
            ids[first:last + 1] = k
        return ids, layouts

    def evaluate(self, traj: JointTrajectory, schedule: GraspSchedule | None = None) -> CheckReport:
        t0 = time.perf_counter()
        q = traj.q
        T = len(q)
        lid, layouts = self._layouts(schedule, T)
        levers = np.stack([lay.lever for lay in layouts])  # [L, 12]
        seg_lever = levers[lid[:-1]] if T > 1 else levers[:0]
        counts = substep_counts(q, seg_lever, self.cfg.resolution, self.cfg.max_substeps)
        Q, step, sub = subdivide(q, counts)
        cfg_layout = lid[step]
        dmin, arg = self._minima(Q, cfg_layout, layouts)
        start_contacts, start_allowed = [], 0.0
        allowed = {SUPPORT: self.cfg.contact_tol, APPROACH: self.cfg.grasp_approach_depth}
        if self.cfg.start_contact_depth > 0 and np.any(self._effective(dmin[:1], allowed) < 0):
            relabeled = self._start_contact_layouts(q[0], layouts, lid[0], allowed)
            if relabeled is not None:
                layouts, start_contacts = relabeled
                start_allowed = max(c["depth"] for c in start_contacts) + self.cfg.contact_tol
                allowed[START] = start_allowed
                dmin, arg = self._minima(Q, cfg_layout, layouts)
        N = len(Q)
        # resting contact of a held object is not a collision: that group counts only below
        # -contact_tol; nor is the touch of a hand on the object it is about to grasp, down to
        # -grasp_approach_depth, nor a contact the trajectory starts in, down to its start depth
        # plus contact_tol
        eff = self._effective(dmin, allowed)
        dcfg = eff.min(axis=1)  # [N]
        gcfg = eff.argmin(axis=1)
        if not np.isfinite(dcfg).any():  # only resting contacts were checked
            dcfg = dmin.min(axis=1)
            gcfg = dmin.argmin(axis=1)
        per_step = np.full(T, np.inf)
        np.minimum.at(per_step, step, dcfg)
        i = int(np.argmin(dcfg))
        worst = float(dcfg[i])
        groups = {}
        for g, gname in enumerate(GROUPS):
            col = dmin[:, g]
            if not np.isfinite(col).any():
                continue
            j = int(np.argmin(col))
            groups[gname] = {"worst": float(col[j]), "step": int(step[j]), "substep": int(sub[j]),
                             "pair": self._pair_names(layouts[cfg_layout[j]], arg[j, g])}
        where = {"step": int(step[i]), "substep": int(sub[i]),
                 "pair": self._pair_names(layouts[cfg_layout[i]], arg[i, gcfg[i]]), "group": GROUPS[gcfg[i]]}
        # certified lower bound between consecutive checked configurations of a segment
        dq = np.diff(Q, axis=0)
        lev = levers[cfg_layout[:-1]]
        b = arm_motion_bounds(dq, lev) if len(dq) else np.zeros((0, 2))
        delta = 2.0 * b.max(axis=1) if len(b) else np.zeros(0)
        # (an allowed touch before a grasp counts from its depth: it may deepen between two checked
        # configurations; resting contact does not move into what it rests on)
        left = np.minimum(dcfg, dmin[:, APPROACH] + self.cfg.grasp_approach_depth)
        if start_contacts:
            left = np.minimum(left, dmin[:, START] + start_allowed)
        swept = 0.5 * (left[:-1] + left[1:] - delta)
        swept_lb = float(swept.min()) if len(swept) else worst
        details = {"groups": groups, "contact_tol": self.cfg.contact_tol, "n_configurations": int(N), "resolution": self.cfg.resolution,
                   "swept_lower_bound": min(swept_lb, worst), "certified_free": bool(min(swept_lb, worst) > 0),
                   "colliding_configurations": int(np.sum(dcfg < 0)),
                   "grasp_approach_depth": self.cfg.grasp_approach_depth}
        touch = dmin[:, APPROACH]
        if np.any(touch < 0):  # allowed touch (or deeper: then it is also the collision above)
            details["approach_touch_depth"] = float(-touch.min())
        if start_contacts:
            details["start_contacts"] = start_contacts
            details["start_contact_allowed"] = start_allowed
        if worst < 0:
            details["penetration_depth"] = -worst
        return CheckReport(self.name, worst > 0.0, worst, "m", where, self.cfg.margin, per_step, details,
                           time_ms=1e3 * (time.perf_counter() - t0))

    def _minima(self, Q: np.ndarray, cfg_layout: np.ndarray, layouts: list) -> tuple[np.ndarray, np.ndarray]:
        """Per checked configuration and group: minimum signed distance and its pair."""
        dmin = np.full((len(Q), len(GROUPS)), np.inf)
        arg = np.full((len(Q), len(GROUPS)), -1, np.int64)
        for k, lay in enumerate(layouts):
            sel = np.flatnonzero(cfg_layout == k)
            if len(sel):
                dmin[sel], arg[sel] = self.world.group_minima(Q[sel], lay)
        return dmin, arg

    @staticmethod
    def _effective(dmin: np.ndarray, allowed: dict) -> np.ndarray:
        """``dmin`` with the allowed touches of a group (``{group id: depth}``) set to inf."""
        eff = dmin.copy()
        for g, depth in allowed.items():
            eff[:, g] = np.where(eff[:, g] < -depth, eff[:, g], np.inf)
        return eff

    def _start_contact_layouts(self, q0: np.ndarray, layouts: list, first: int, allowed: dict):
        """(layouts with the pairs colliding at q0 in group ``start_contact``, their
        ``[{"pair", "depth"}]``), or None when a pair at q0 is deeper than
        ``start_contact_depth`` (the start is in collision)."""
        lay0 = layouts[first]
        contacts = [(p, d) for p, d in self.world.colliding_pairs(q0, lay0)
                    if d < -allowed.get(int(lay0.group[p]), 0.0)]
        if not contacts or min(d for _, d in contacts) < -self.cfg.start_contact_depth:
            return None
        geoms = {tuple(sorted(map(int, lay0.pairs[p]))) for p, _ in contacts}
        out = []
        for lay in layouts:
            key = np.sort(lay.pairs, axis=1)
            hit = np.array([tuple(map(int, k)) in geoms for k in key], bool) if len(key) else np.zeros(0, bool)
            out.append(dataclasses.replace(lay, group=np.where(hit, START, lay.group)))
        names = [{"pair": self._pair_names(lay0, p), "depth": -d} for p, d in contacts]
        log.info("trajectory starts in contact: %s", ", ".join(f"{'-'.join(c['pair'])} {1e3 * c['depth']:.1f} mm"
                                                             for c in names))
        return out, names

    def _pair_names(self, layout, p: int) -> list[str]:
        if p < 0:
            return []
        a, b = layout.pairs[int(p)]
        return [self.world.geometry.names[int(a)], self.world.geometry.names[int(b)]]
