"""Wire formats: ``rotri-proposal/1`` in, ``rotri-plan/1`` and ``rotri-report/1`` out.

JSON Schemas for each live in ``rotri_exec/schemas/``; examples in ``examples/``. These
functions turn the JSON dicts into validated :mod:`rotri_exec.types` objects and back.
Errors are :class:`~rotri_exec.exceptions.InvalidInput` naming the field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from rotri_exec.boundary import check_proposal_dict, decode_json, load_json_file
from rotri_exec.exceptions import FormatVersionError, InvalidInput, ObjectNotFound
from rotri_exec.jsonsafe import to_jsonable  # noqa: F401  (re-exported: the wire formats' encoder)
from rotri_exec.spatial import normalize_quat
from rotri_exec.types import (
    ARMS,
    ArmTrajectory,
    Keyposes,
    Proposal,
    RobotStateIn,
    Scene,
    as_array,
    as_gripper,
)

PROPOSAL_FORMAT = "rotri-proposal/1"
PLAN_FORMAT = "rotri-plan/1"
REPORT_FORMAT = "rotri-report/1"
SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"


def _require(d: dict, key: str, field: str):
    if not isinstance(d, dict):
        raise InvalidInput(field, f"expected an object, got {type(d).__name__}")
    if key not in d:
        raise InvalidInput(f"{field}.{key}" if field else key, "missing required field")
    return d[key]


def loads(text: str | bytes) -> Any:
    """Parse JSON strictly (:func:`rotri_exec.boundary.decode_json`): NaN / Infinity literals,
    invalid UTF-8, over-deep nesting and out-of-range numbers are errors naming the field."""
    return decode_json(text, "json")


def load_file(path: str | Path) -> Any:
    """A JSON file through the input boundary (size, UTF-8, strict JSON)."""
    return load_json_file(path)


def parse_proposal(data: Any, max_steps: int | None = None, what: str = "body") -> Proposal:
    """Decoded JSON -> :class:`~rotri_exec.types.Proposal` through the whole boundary (the
    strict model, then :func:`proposal_from_dict`'s deep checks)."""
    return proposal_from_dict(data, max_steps=max_steps, what=what)


def read_proposal(path: str | Path, max_steps: int | None = None) -> Proposal:
    """A proposal file (``-``: standard input) through the whole boundary."""
    return parse_proposal(load_json_file(path), max_steps, what=str(path))


def _check_names(d: dict) -> None:
    """Object names the proposal refers to (``object``, ``scene.held.*``, ``scene.attached``)
    exist in its scene: an unknown one names its field."""
    scene = d.get("scene")
    if not isinstance(scene, dict):
        return
    objs = scene.get("objects") or []
    names = [o.get("name") for o in objs if isinstance(o, dict)] if isinstance(objs, list) else []
    held = scene.get("held") or {}
    if isinstance(held, dict):
        for arm in ARMS:
            h = held.get(arm)
            if h is not None and h not in names:
                raise ObjectNotFound(h, names, field=f"scene.held.{arm}")
    attached = scene.get("attached") or {}
    if isinstance(attached, dict):
        for part, to in attached.items():
            for n, where in ((part, f"scene.attached.{part}"), (to, f"scene.attached.{part}")):
                if n not in names:
                    raise ObjectNotFound(n, names, field=where)
    obj = d.get("object")
    if obj is not None and obj not in names:
        raise ObjectNotFound(obj, names, field="object")


def proposal_from_dict(d: Any, max_steps: int | None = None, what: str = "proposal") -> Proposal:
    """``rotri-proposal/1`` dict (decoded JSON) -> :class:`Proposal`, validated.

    First the strict model (:func:`rotri_exec.boundary.check_proposal_dict`: JSON numbers
    only, sensible ranges, at most ``max_steps`` dense steps, default
    ``ExecutorConfig.max_steps``), then the deep checks (unit quaternions, lengths against T,
    object names). ``what`` names the whole input in messages.
    """
    if not isinstance(d, dict):
        raise InvalidInput(what, f"expected a JSON object (a rotri-proposal/1), got {type(d).__name__}")
    fmt = d.get("format")
    if fmt != PROPOSAL_FORMAT:
        raise FormatVersionError("format", PROPOSAL_FORMAT, fmt)
    check_proposal_dict(d, max_steps, what)
    _check_names(d)
    robot = d.get("robot", "dual_xarm6")
    if robot != "dual_xarm6":
        raise InvalidInput("robot", f"unknown robot {robot!r}; valid: dual_xarm6")
    st = _require(d, "state", "")
    state = RobotStateIn.create(_require(st, "q", "state"), st.get("gripper", {"left": 1.0, "right": 1.0}))
    dense = _require(d, "dense", "")
    arms = {}
    for arm in ARMS:
        a = _require(dense, arm, "dense")
        arms[arm] = ArmTrajectory.create(_require(a, "pose", f"dense.{arm}"),
                                         _require(a, "gripper", f"dense.{arm}"), f"dense.{arm}")
    keyposes = None
    if d.get("keyposes") is not None:
        kd = d["keyposes"]
        kp = {}
        for arm in ARMS:
            a = _require(kd, arm, "keyposes")
            kp[arm] = ArmTrajectory.create(_require(a, "pose", f"keyposes.{arm}"),
                                           _require(a, "gripper", f"keyposes.{arm}"), f"keyposes.{arm}")
        if len(kp["left"]) != len(kp["right"]):
            raise InvalidInput("keyposes", "left and right must have the same number of keyposes")
        idx = as_array(_require(kd, "index", "keyposes"), "keyposes.index", (len(kp["left"]),))
        if np.any(idx != np.round(idx)):
            raise InvalidInput("keyposes.index", "indices must be integers")
        keyposes = Keyposes(kp["left"], kp["right"], idx.astype(int))
    scene = Scene.from_dict(d["scene"], "scene") if d.get("scene") is not None else None
    rotri = None
    if d.get("rotri") is not None:
        rotri = as_array(d["rotri"], "rotri", (len(arms["left"]), 21))
    pointflow = None
    if d.get("pointflow") is not None:
        pointflow = as_array(d["pointflow"], "pointflow", (None, None, 3))
    dt = d.get("dt")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float))):
        raise InvalidInput("dt", f"expected a number, got {dt!r}")
    obj = d.get("object")
    if obj is not None and not isinstance(obj, str):
        raise InvalidInput("object", f"expected an object name, got {obj!r}")
    return Proposal(state=state, left=arms["left"], right=arms["right"], dt=None if dt is None else float(dt),
                    keyposes=keyposes, scene=scene, object=obj, rotri=rotri, pointflow=pointflow, robot=robot)


def proposal_to_dict(p: Proposal) -> dict:
    d: dict[str, Any] = {
        "format": PROPOSAL_FORMAT,
        "robot": p.robot,
        "state": {"q": p.state.q.tolist(), "gripper": {"left": float(p.state.gripper[0]),
                                                       "right": float(p.state.gripper[1])}},
        "dense": {arm: {"pose": getattr(p, arm).pose.tolist(), "gripper": getattr(p, arm).gripper.tolist()}
                  for arm in ARMS},
    }
    if p.dt is not None:
        d["dt"] = p.dt
    if p.keyposes is not None:
        d["keyposes"] = {arm: {"pose": getattr(p.keyposes, arm).pose.tolist(),
                               "gripper": getattr(p.keyposes, arm).gripper.tolist()} for arm in ARMS}
        d["keyposes"]["index"] = p.keyposes.index.tolist()
    if p.scene is not None:
        d["scene"] = p.scene.to_dict()
    if p.object is not None:
        d["object"] = p.object
    if p.rotri is not None:
        d["rotri"] = p.rotri.tolist()
    if p.pointflow is not None:
        d["pointflow"] = p.pointflow.tolist()
    return d




def _np_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(f"{type(o).__name__} is not JSON serialisable")


def dumps(x: Any, indent: int | None = None) -> str:
    """JSON text; non-finite floats become null (valid JSON, never ``NaN``).

    The common case (everything finite) is one ``json.dumps`` call; only when a
    non-finite value is present is the structure walked to replace it.
    """
    try:
        return json.dumps(x, indent=indent, allow_nan=False, default=_np_default)
    except ValueError:
        return json.dumps(to_jsonable(x), indent=indent, allow_nan=False)


# ---- PerAct2 bimanual action layout -------------------------------------------------
# 18-D per step, RIGHT arm first: per arm [x, y, z, qx, qy, qz, qw, gripper_open, ignore_collisions].
PERACT2_DIM = 18


def to_peract2(left_pose, left_gripper, right_pose, right_gripper, ignore_collisions=(0.0, 0.0)) -> np.ndarray:
    """Per-arm poses [T, 7] and openness [T] -> PerAct2 actions [T, 18] (right arm first)."""
    lp, rp = np.atleast_2d(left_pose), np.atleast_2d(right_pose)
    lg, rg = np.atleast_1d(left_gripper), np.atleast_1d(right_gripper)
    T = len(lp)
    ic_l = np.full(T, float(ignore_collisions[0]))
    ic_r = np.full(T, float(ignore_collisions[1]))
    return np.concatenate([rp, (rg > 0.5)[:, None].astype(float), ic_r[:, None],
                           lp, (lg > 0.5)[:, None].astype(float), ic_l[:, None]], axis=1)


def from_peract2(actions) -> dict[str, dict[str, np.ndarray]]:
    """PerAct2 actions [T, 18] -> {"left": {"pose", "gripper", "ignore_collisions"}, "right": ...}."""
    a = as_array(actions, "actions", (None, PERACT2_DIM))
    out = {}
    for arm, o in (("right", 0), ("left", 9)):
        pose = a[:, o:o + 7].copy()
        pose[:, 3:] = normalize_quat(pose[:, 3:], f"actions.{arm}.quaternion", strict=True)
        out[arm] = {"pose": pose, "gripper": as_gripper(a[:, o + 7], f"actions.{arm}.gripper"),
                    "ignore_collisions": a[:, o + 8] > 0.5}
    return out


def proposal_to_arrays(p: Proposal) -> dict[str, np.ndarray]:
    """Plain numpy arrays: q0 [12], targets [T, 2, 7], gripper [T, 2], rotri [T, 21] if any."""
    out = {"q0": p.state.q, "gripper0": p.state.gripper, "targets": p.targets(), "gripper": p.grippers()}
    if p.rotri is not None:
        out["rotri"] = p.rotri
    if p.keyposes is not None:
        out["keypose_index"] = p.keyposes.index
        out["keypose_targets"] = np.stack([p.keyposes.left.pose, p.keyposes.right.pose], axis=1)
    return out


def load_schema(name: str) -> dict:
    """The JSON Schema of a format: 'proposal', 'plan' or 'report'."""
    return json.loads((SCHEMA_DIR / f"rotri-{name}-1.schema.json").read_text())
