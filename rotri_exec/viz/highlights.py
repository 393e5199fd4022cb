"""Colliding and near-miss pairs of a ``rotri-report/1``, drawn in red / orange.

For each pair a checker reports (a failed check whose ``where`` names a ``pair``: red;
an entry of ``near_misses``: orange) this draws, under ``/highlights/<a>--<b>``:

- ``a`` and ``b``: the two collision objects at the reported step, 3 mm inflated, unlit
  red (or orange), so they cover the robot's own primitives;
- ``witness/a``, ``witness/b``: the witness (nearest) points, and ``witness/line``
  between them. A large shape (the table) is marked by a 12 cm patch at its witness
  point instead of being drawn whole. The report's witness points are used where it has them (``witness``,
  ``witness_points``, ``nearest_points``, ``points`` as [2, 3], or ``point_a`` and
  ``point_b``, in the entry or its ``where``); otherwise they are computed with
  ``coal.distance`` at the step's configuration. A ``where`` with a ``substep`` (swept
  checking between step i and i+1) is searched over that segment (``substep`` 0 is the
  step itself); a pair without a step over the whole trajectory.

Accepted entries: the checker's ``{"name", "passed", "worst", "where": {"step",
"substep", "pair"}, "details": {"groups": {g: {"worst", "pair"}}}}`` (every group whose
worst is < 0 is a colliding pair) and near misses ``{"name", "value", "margin", "where"}``.

Pair members are geometry object names (``model.geom_model.geometryObjects[i].name``),
scene object names, ``table``, or link names (then the closest primitives of the two
links are used).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace

import coal
import meshcat
import meshcat.geometry as mg
import numpy as np

from rotri_exec.exceptions import InvalidInput, NotFound
from rotri_exec.geometry.convert import coal_shape, transform
from rotri_exec.model import DualArmModel
from rotri_exec.spatial import pose_to_matrix
from rotri_exec.state import RobotState
from rotri_exec.types import Scene
from rotri_exec.viz.shapes import (
    COLORS,
    coal_geometry,
    flat_material,
    segment_matrix,
    shape_geometry,
    unit_rod,
)
from rotri_exec.viz.viewer import at

log = logging.getLogger(__name__)

HIGHLIGHTS = "highlights"
INFLATE = 0.003  # [m]
WITNESS_RADIUS = 0.01  # [m]
_WITNESS_KEYS = ("witness", "witness_points", "nearest_points", "points")
SEGMENT_SAMPLES = 20  # configurations searched in a swept segment
GROUP_TOLERANCE = 1e-4  # [m] a group's touching contact (an object resting on the table) is not a collision
LARGE = 0.4  # [m] shapes wider than this (the table) are marked by a patch at the witness point
PATCH = 0.12  # [m] side of that patch


@dataclass(frozen=True)
class PairHit:
    """One reported pair: kind ``collision`` or ``near_miss``, names, step, distance [m]."""

    kind: str
    a: str
    b: str
    step: float | None = None
    distance: float | None = None
    witness: np.ndarray | None = None  # [2, 3] world points on a and b
    check: str = ""
    swept: bool = False  # the report located it between step and step + 1

    @property
    def key(self) -> str:
        return f"{self.a}--{self.b}"


def _witness(entry: dict) -> np.ndarray | None:
    for src in (entry, entry.get("where") or {}):
        if src.get("point_a") is not None and src.get("point_b") is not None:
            src = {"witness": [src["point_a"], src["point_b"]]}
        for k in _WITNESS_KEYS:
            w = src.get(k)
            if w is not None:
                w = np.asarray(w, float)
                if w.shape != (2, 3) or not np.all(np.isfinite(w)):
                    raise InvalidInput(k, f"witness points must be [2, 3] finite numbers, got {w.shape}")
                return w
    return None


def _hit(entry: dict, kind: str) -> PairHit | None:
    if not isinstance(entry, dict):
        raise InvalidInput("report entry", f"expected an object, got {type(entry).__name__}")
    where = entry.get("where") or {}
    pair = where.get("pair", entry.get("pair"))
    if pair is None:
        return None
    if not (isinstance(pair, (list, tuple)) and len(pair) == 2 and all(isinstance(p, str) for p in pair)):
        raise InvalidInput("where.pair", f"expected two geometry names, got {pair!r}")
    step = where.get("step", entry.get("step"))
    dist = next((entry[k] for k in ("distance", "worst", "value") if entry.get(k) is not None), None)
    return PairHit(kind, pair[0], pair[1], None if step is None else float(step),
                   None if dist is None else float(dist), _witness(entry), str(entry.get("name", "")),
                   swept=bool(where.get("substep")))  # substep 0 is the step itself


def pairs_from_report(report: dict) -> list[PairHit]:
    """Colliding pairs (failed pair checks) and near misses of a ``rotri-report/1`` dict.

    A pair listed both ways is kept once, as a collision; repeated entries keep the
    smallest distance.
    """
    if not isinstance(report, dict) or report.get("format") != "rotri-report/1":
        raise InvalidInput("report.format", f"expected 'rotri-report/1', got "
                           f"{report.get('format') if isinstance(report, dict) else report!r}")
    hits: dict[frozenset, PairHit] = {}
    entries = []
    for c in report.get("checks", []):
        if c.get("passed", True):
            continue
        entries.append((c, "collision"))
        for g in ((c.get("details") or {}).get("groups") or {}).values():
            if isinstance(g, dict) and g.get("pair") and g.get("worst") is not None and g["worst"] < -GROUP_TOLERANCE:
                where = {k: g[k] for k in ("step", "substep", "pair") if g.get(k) is not None}
                entries.append(({"name": c.get("name", ""), "worst": g["worst"], "where": where}, "collision"))
    entries += [(c, "near_miss") for c in report.get("near_misses", [])]
    for entry, kind in entries:
        h = _hit(entry, kind)
        if h is None:
            continue
        k = frozenset((h.a, h.b))
        old = hits.get(k)
        if old is None or (old.kind == "near_miss" and kind == "collision") or (
                old.kind == kind and h.distance is not None and (old.distance is None or h.distance < old.distance)):
            hits[k] = h
    return list(hits.values())


class _Geometries:
    """Resolve pair member names to (coal geometry, world 4x4) at a configuration."""

    def __init__(self, model: DualArmModel, scene: Scene | None, object_poses: dict | None):
        self.model = model
        self.scene = scene
        self.object_poses = object_poses or {}
        self.geoms = model.geom_model.geometryObjects
        self.by_name = {g.name: i for i, g in enumerate(self.geoms)}

    def candidates(self, name: str) -> list[int | str]:
        if name in self.by_name:
            return [self.by_name[name]]
        if self.scene is not None and name in self.scene.names:
            return [name]
        idx = [i for i in range(len(self.geoms)) if self.model.link_of(i) == name]
        if idx:
            return idx
        valid = list(self.by_name) + (list(self.scene.names) if self.scene else [])
        raise NotFound("collision object", name, valid)

    def shape(self, c, state: RobotState, step: int, inflate: float = 0.0):
        """(coal geometry, world 4x4, meshcat geometry, meshcat offset) of a candidate."""
        if isinstance(c, str):
            o = self.scene.object(c)
            poses = self.object_poses.get(c)
            pose = o.pose if poses is None else poses[min(step, len(poses) - 1)]
            geom, offset = shape_geometry(o.shape, inflate)
            return coal_shape(o.shape), pose_to_matrix(pose), geom, offset
        geom, offset = coal_geometry(self.geoms[c].geometry, inflate)
        return self.geoms[c].geometry, state.geom_data.oMg[c].homogeneous, geom, offset






def pair_distance(g1, T1: np.ndarray, g2, T2: np.ndarray) -> tuple[float, np.ndarray]:
    """Signed distance [m] (positive = free) and witness points [2, 3] (world) of two shapes."""
    req = coal.DistanceRequest()
    req.enable_signed_distance = True
    res = coal.DistanceResult()
    d = coal.distance(g1, transform(T1), g2, transform(T2), req, res)
    return float(d), np.stack([np.array(res.getNearestPoint1()), np.array(res.getNearestPoint2())])


def _q_at(q: np.ndarray, step: float) -> tuple[np.ndarray, int]:
    s = float(np.clip(step, 0, len(q) - 1))
    i0 = int(np.floor(s))
    i1 = min(i0 + 1, len(q) - 1)
    f = s - i0
    return (1.0 - f) * q[i0] + f * q[i1], round(s)


def _extent(geom) -> float:
    """Largest dimension of a meshcat geometry [m]."""
    if isinstance(geom, mg.Box):
        return float(max(geom.lengths))
    if isinstance(geom, mg.Sphere):
        return 2.0 * geom.radius
    if isinstance(geom, mg.Cylinder):  # meshcat's cylinder has a top and a bottom radius
        return float(max(geom.height, 2.0 * max(geom.radiusTop, geom.radiusBottom)))
    if isinstance(geom, mg.TriangularMeshGeometry):
        return float(np.ptp(geom.vertices, axis=0).max())
    return 0.0


def _patch(T: np.ndarray, point: np.ndarray):
    """A flat square at ``point`` in the orientation of the shape frame ``T``."""
    P = T.copy()
    P[:3, 3] = point
    return P, mg.Box([PATCH, PATCH, 2.0 * INFLATE + 0.002])


def highlight_pairs(vis: meshcat.Visualizer, model: DualArmModel, report: dict, q: np.ndarray | None = None,
                    scene: Scene | None = None, object_poses: dict | None = None,
                    prefix: str = HIGHLIGHTS, opacity: float = 1.0) -> list[PairHit]:
    """Highlight a report's colliding (red) and near-miss (orange) pairs.

    Args:
        vis: the viewer handle.
        model: the dual-arm model.
        report: a ``rotri-report/1`` dict.
        q: [N, 12] the joint trajectory the report's steps index (None: only pairs whose
            report carries witness points can be drawn, as points and a line).
        scene: the scene objects (for pairs involving an object).
        object_poses: {name: [N, 7]} object poses along ``q`` (held objects move).
        prefix: tree path (``highlights``).
        opacity: of the ghosts (1: opaque, pure red / orange; less for a report about
            another trajectory, e.g. the one before projection).

    Returns:
        The pairs drawn, with the witness points and distance that were drawn.
    """
    hits = pairs_from_report(report)
    at(vis, prefix).delete()
    resolver = _Geometries(model, scene, object_poses)
    state = RobotState(model)
    drawn = []
    for h in hits:
        color = COLORS["collision"] if h.kind == "collision" else COLORS["near_miss"]
        node = at(vis, f"{prefix}/{h.key}")
        ca, cb = resolver.candidates(h.a), resolver.candidates(h.b)
        if q is None:
            if h.witness is None:
                log.warning("pair %s: no trajectory and no witness points; not drawn", h.key)
                continue
        else:
            q = np.asarray(q, float)
            if h.step is None:  # the step where the pair is closest
                steps = range(len(q))
            elif h.swept:
                steps = np.linspace(h.step, min(h.step + 1, len(q) - 1), SEGMENT_SAMPLES + 1)
            else:
                steps = [h.step]
            best = None
            for s in steps:
                qs, si = _q_at(q, s)
                state.update(qs)
                for a in ca:
                    for b in cb:
                        ga, Ta, ma, oa = resolver.shape(a, state, si, INFLATE)
                        gb, Tb, mb, ob = resolver.shape(b, state, si, INFLATE)
                        d, w = pair_distance(ga, Ta, gb, Tb)
                        if best is None or d < best[0]:
                            best = (d, w, s, (Ta @ oa, ma), (Tb @ ob, mb))
            d, w, s, (Ta, ma), (Tb, mb) = best
            if _extent(ma) > LARGE:
                Ta, ma = _patch(Ta, w[0])
            if _extent(mb) > LARGE:
                Tb, mb = _patch(Tb, w[1])
            for sub, (T, geom) in (("a", (Ta, ma)), ("b", (Tb, mb))):
                at(vis, f"{prefix}/{h.key}/{sub}").set_object(geom, flat_material(color, opacity))
                at(vis, f"{prefix}/{h.key}/{sub}").set_transform(T)
            h = replace(h, step=float(s), distance=h.distance if h.distance is not None else d,
                        witness=h.witness if h.witness is not None else w)
        for sub, p in zip(("a", "b"), h.witness):
            T = np.eye(4)
            T[:3, 3] = p
            node[f"witness/{sub}"].set_object(mg.Sphere(WITNESS_RADIUS), flat_material(COLORS["witness_line"]))
            node[f"witness/{sub}"].set_transform(T)
        T, scale = segment_matrix(h.witness[0], h.witness[1])
        node["witness/line"].set_object(unit_rod(0.003), flat_material(COLORS["witness_line"]))
        node["witness/line"].set_transform(T @ np.diag([*scale, 1.0]))
        drawn.append(h)
    return drawn
