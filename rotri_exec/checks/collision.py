"""Swept collision check along a joint trajectory, with held objects and pair groups."""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from rotri_exec.budget import Deadline
from rotri_exec.geometry.sets import GROUP_ID, GROUPS
from rotri_exec.geometry.sweep import arm_motion_bounds, subdivide, substep_counts
from rotri_exec.geometry.world import CollisionWorld
from rotri_exec.grasping.schedule import GraspSchedule

from .config import CheckConfig
from .context import CheckContext
from .report import CheckReport

log = logging.getLogger(__name__)
SUPPORT = GROUP_ID["held_support"]
APPROACH = GROUP_ID["grasp_approach"]
# the groups whose contact a trajectory may start in (not the robot's own: self, inter-arm)
START_ID = GROUP_ID["start_contact"]
START_GROUPS = {GROUP_ID[g] for g in ("table", "object", "held", "held_support", "grasp_approach")}
CHUNK = 8192  # checked configurations per kernel call (the deadline is checked between calls)
KEPT = 4  # reports kept for a repeated evaluation of the same trajectory


class CollisionCheck:
    """Minimum signed distance [m] over every checked configuration (positive = free).

    Segments are subdivided so that no point moves more than ``resolution`` between checked
    configurations (:mod:`.sweep`). Reports the worst pair, step and sub-step, the per-group
    worst (self_left, self_right, inter_arm, table, object, held, held_support, grasp_approach;
    the last two are allowed touches down to ``contact_tol`` / ``grasp_approach_depth``; start_contact:
    each pair of the environment groups the trajectory starts in collision with, down to
    ``start_contact_depth``, may stay in contact no deeper than its own start depth plus
    ``contact_tol`` until it first separates, then counts as its group again), the penetration depth
    when colliding and a certified lower bound of the distance between checked configurations.

    The same trajectory (joints and grippers, bit for bit) in the same scene and collision world
    is checked once: the check depends on nothing else (its grasp schedule is a function of the
    two and the config). The last :data:`KEPT` reports are kept; :meth:`forget` drops them.
    """

    name = "collision"

    def __init__(self, config: CheckConfig):
        self.cfg = config
        self._kept: list = []  # (world, scene, q, gripper, report)

    def forget(self) -> None:
        """Drop the kept reports (a caller starting unrelated work)."""
        self._kept = []

    def evaluate(self, ctx: CheckContext) -> CheckReport:
        """Reads ``ctx.traj``, ``ctx.world``, ``ctx.scene``, ``ctx.schedule`` and ``ctx.deadline``."""
        traj = ctx.traj
        for world, scene, q, g, rep in self._kept:
            if (world is ctx.world and scene is ctx.scene and np.array_equal(q, traj.q)
                    and np.array_equal(g, traj.gripper)):
                ctx.deadline.check("checks")  # a spent budget stops here as it does before a check's first chunk
                return rep
        rep = self._check(ctx.world, traj.q, ctx.schedule, ctx.deadline)
        self._kept = [*self._kept[-(KEPT - 1):], (ctx.world, ctx.scene, np.array(traj.q), np.array(traj.gripper), rep)]
        return rep

    @staticmethod
    def _layouts(world: CollisionWorld, schedule: GraspSchedule | None, T: int):
        """Per step: layout id, and the layouts (one per run of constant holding)."""
        if schedule is None or not schedule.names:
            return np.zeros(T, np.int64), [world.layout()]
        ids = np.zeros(T, np.int64)
        layouts = []
        names = schedule.names
        for k, (first, last, _phase, _held) in enumerate(schedule.intervals(carried=True)):
            held = schedule.held_at(first)
            free = {n: schedule.object_poses[first, i] for i, n in enumerate(names)}
            layouts.append(world.layout(held, free, schedule.carried_at(first), schedule.approaching_at(first)))
            ids[first:last + 1] = k
        return ids, layouts

    def _check(self, world: CollisionWorld, q: np.ndarray, schedule: GraspSchedule | None,
               deadline: Deadline) -> CheckReport:
        t0 = time.perf_counter()
        T = len(q)
        lid, layouts = self._layouts(world, schedule, T)
        levers = np.stack([lay.lever for lay in layouts])  # [L, 12]
        seg_lever = levers[lid[:-1]] if T > 1 else levers[:0]
        counts = substep_counts(q, seg_lever, self.cfg.swept_resolution, self.cfg.max_substeps)
        Q, step, sub = subdivide(q, counts)
        cfg_layout = lid[step]
        dmin, arg = self._minima(world, deadline, Q, cfg_layout, layouts)
        ng = len(GROUPS)
        allowed = {SUPPORT: self.cfg.contact_tol, APPROACH: self.cfg.grasp_approach_depth}
        start_contacts, start_until = [], np.zeros(0, np.int64)
        if self.cfg.start_contact_depth > 0 and np.any(self._effective(dmin[:1], allowed) < 0):
            found = self._start_contact_layouts(world, q[0], layouts, lid[0], allowed)
            if found is not None:
                layouts, start_contacts, orig = found
                dmin, arg = self._minima(world, deadline, Q, cfg_layout, layouts, ng + len(start_contacts))
        N = len(Q)
        # resting contact of a held object is not a collision: that group counts only below
        # -contact_tol; nor is the touch of a hand on the object it is about to grasp, down to
        # -grasp_approach_depth
        eff = self._effective(dmin[:, :ng], allowed)
        if start_contacts:
            # a pair the trajectory starts in (own column ng + i): down to its start depth plus
            # contact_tol until it first separates, then as its own group again
            cols, start_until = [], np.zeros(len(start_contacts), np.int64)
            by_group = np.zeros(ng)  # each group's allowed depth
            for g, depth in allowed.items():
                by_group[g] = depth
            for i, c in enumerate(start_contacts):
                d = dmin[:, ng + i]
                sep = np.flatnonzero(d >= 0.0)
                start_until[i] = sep[0] if len(sep) else N
                active = np.arange(N) < start_until[i]
                later = by_group[orig[cfg_layout, i]]  # (orig -1 where the pair is absent: inf distances)
                depth = np.where(active, c["depth"] + self.cfg.contact_tol, later)
                cols.append(np.where(d < -depth, d, np.inf))
                c["allowed"] = c["depth"] + self.cfg.contact_tol
                c["until_step"] = int(step[start_until[i]]) if start_until[i] < N else int(T - 1)
            eff = np.concatenate([eff, np.stack(cols, 1)], 1)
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
            if g == START_ID:  # the start contacts' own columns
                if not start_contacts:
                    continue
                j, c = np.unravel_index(int(np.argmin(dmin[:, ng:])), (N, dmin.shape[1] - ng))
                col = ng + int(c)
            else:
                j, col = int(np.argmin(dmin[:, g])), g
            if not np.isfinite(dmin[j, col]):
                continue
            groups[gname] = {"worst": float(dmin[j, col]), "step": int(step[j]), "substep": int(sub[j]),
                             "pair": _pair_names(world, layouts[cfg_layout[j]], arg[j, col])}
        g = int(gcfg[i])
        if g >= ng:  # a start contact: within its allowance window, or its own group again after
            g = START_ID if i < start_until[g - ng] else int(orig[cfg_layout[i], g - ng])
        where = {"step": int(step[i]), "substep": int(sub[i]),
                 "pair": _pair_names(world, layouts[cfg_layout[i]], arg[i, gcfg[i]]), "group": GROUPS[g]}
        # certified lower bound between consecutive checked configurations of a segment
        dq = np.diff(Q, axis=0)
        lev = levers[cfg_layout[:-1]]
        b = arm_motion_bounds(dq, lev) if len(dq) else np.zeros((0, 2))
        delta = 2.0 * b.max(axis=1) if len(b) else np.zeros(0)
        # (an allowed touch before a grasp counts from its depth: it may deepen between two checked
        # configurations; resting contact does not move into what it rests on)
        left = np.minimum(dcfg, dmin[:, APPROACH] + self.cfg.grasp_approach_depth)
        for k, c in enumerate(start_contacts):
            left = np.minimum(left, np.where(np.arange(N) < start_until[k], dmin[:, ng + k] + c["allowed"], np.inf))
        swept = 0.5 * (left[:-1] + left[1:] - delta)
        swept_lb = float(swept.min()) if len(swept) else worst
        details = {"groups": groups, "contact_tol": self.cfg.contact_tol, "n_configurations": int(N), "resolution": self.cfg.swept_resolution,
                   "swept_lower_bound": min(swept_lb, worst), "certified_free": bool(min(swept_lb, worst) > 0),
                   "colliding_configurations": int(np.sum(dcfg < 0)),
                   "grasp_approach_depth": self.cfg.grasp_approach_depth}
        touch = dmin[:, APPROACH]
        if np.any(touch < 0):  # allowed touch (or deeper: then it is also the collision above)
            details["approach_touch_depth"] = float(-touch.min())
        if start_contacts:
            details["start_contacts"] = start_contacts
        if worst < 0:
            details["penetration_depth"] = -worst
        return CheckReport(self.name, worst > 0.0, worst, "m", where, self.cfg.near_miss_distance, per_step, details,
                           time_ms=1e3 * (time.perf_counter() - t0))

    @staticmethod
    def _minima(world: CollisionWorld, deadline: Deadline, Q: np.ndarray, cfg_layout: np.ndarray, layouts: list,
                n_groups: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Per checked configuration and group (column): minimum signed distance and its pair."""
        ng = n_groups or len(GROUPS)
        dmin = np.full((len(Q), ng), np.inf)
        arg = np.full((len(Q), ng), -1, np.int64)
        for k, lay in enumerate(layouts):
            sel = np.flatnonzero(cfg_layout == k)
            for a in range(0, len(sel), CHUNK):
                deadline.check("checks")
                part = sel[a:a + CHUNK]
                dmin[part], arg[part] = world.group_minima(Q[part], lay, n_groups=ng)
        return dmin, arg

    @staticmethod
    def _effective(dmin: np.ndarray, allowed: dict) -> np.ndarray:
        """``dmin`` with the allowed touches of a group (``{group id: depth}``) set to inf."""
        eff = dmin.copy()
        for g, depth in allowed.items():
            eff[:, g] = np.where(eff[:, g] < -depth, eff[:, g], np.inf)
        return eff

    def _start_contact_layouts(self, world: CollisionWorld, q0: np.ndarray, layouts: list, first: int, allowed: dict):
        """The pairs of the environment groups (:data:`START_GROUPS`) colliding at q0 beyond
        their group's allowance: (layouts where the i-th has group id ``len(GROUPS) + i``, their
        ``[{"pair", "group", "depth"}]``, their original group per layout [L, n]), or None when
        there is none or a colliding pair at q0 is deeper than ``start_contact_depth`` or of a
        robot group (the start is in collision)."""
        lay0 = layouts[first]
        contacts = [(p, d) for p, d in world.colliding_pairs(q0, lay0)
                    if d < -allowed.get(int(lay0.group[p]), 0.0)]
        if (not contacts or min(d for _, d in contacts) < -self.cfg.start_contact_depth
                or any(int(lay0.group[p]) not in START_GROUPS for p, _ in contacts)):
            return None
        ng = len(GROUPS)
        geoms = [tuple(sorted(map(int, lay0.pairs[p]))) for p, _ in contacts]
        out, orig = [], np.full((len(layouts), len(contacts)), -1, np.int64)
        for k, lay in enumerate(layouts):
            group = lay.group.copy()
            key = [tuple(sorted(map(int, pr))) for pr in lay.pairs]
            for i, gk in enumerate(geoms):
                for p in (j for j, kk in enumerate(key) if kk == gk):
                    orig[k, i] = group[p]
                    group[p] = ng + i
            out.append(dataclasses.replace(lay, group=group))
        names = [{"pair": _pair_names(world, lay0, p), "group": GROUPS[int(lay0.group[p])], "depth": -d}
                 for p, d in contacts]
        log.info("trajectory starts in contact: %s", ", ".join(f"{'-'.join(c['pair'])} {1e3 * c['depth']:.1f} mm"
                                                             for c in names))
        return out, names, orig


def _pair_names(world: CollisionWorld, layout, p: int) -> list[str]:
    if p < 0:
        return []
    a, b = layout.pairs[int(p)]
    return [world.geometry.names[int(a)], world.geometry.names[int(b)]]
