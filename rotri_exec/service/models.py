"""Pydantic models of the wire formats: the single source of the JSON Schemas and OpenAPI.

``python -m rotri_exec.service.models`` writes ``rotri_exec/schemas/*.schema.json`` from
these models; a test checks that the committed files are current. The HTTP service
uses the same models, so its OpenAPI schema and the JSON Schemas cannot drift apart.
The input models are strict (:mod:`rotri_exec.boundary` validates with ``strict=True``):
a number is a JSON number, never a string or a boolean, and within a physically sensible
range. Deep validation (unit quaternions, shapes against T, object names) is done after by
:func:`rotri_exec.formats.proposal_from_dict`, which names the failing field.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from rotri_exec.limits import DT_MAX_S, DT_MIN_S, JOINT_BOUND_RAD
from rotri_exec.limits import WORKSPACE_BOUND_M as BOUND_M

Coord = Annotated[float, Field(ge=-BOUND_M, le=BOUND_M, allow_inf_nan=False)]
Pose = Annotated[list[Coord], Field(min_length=7, max_length=7,
                                    description=f"[x, y, z, qx, qy, qz, qw], world frame [m]; every entry "
                                                f"within +-{BOUND_M:g}")]
Size = Annotated[float, Field(gt=0, le=BOUND_M, allow_inf_nan=False)]
Openness = Annotated[float, Field(ge=0.0, le=1.0, allow_inf_nan=False, description="gripper openness: 1 open, 0 closed")]


class _Model(BaseModel):
    model_config = ConfigDict(extra="allow", ser_json_inf_nan="null")


class GripperState(_Model):
    left: Openness = 1.0
    right: Openness = 1.0


class State(_Model):
    q: Annotated[list[Annotated[float, Field(ge=-JOINT_BOUND_RAD, le=JOINT_BOUND_RAD, allow_inf_nan=False)]],
                 Field(min_length=12, max_length=12,
                                    description="left joint1..6 then right joint1..6 [rad]")]
    gripper: GripperState = GripperState()


class ArmSequence(_Model):
    pose: Annotated[list[Pose], Field(min_length=1)]
    gripper: Annotated[list[Openness], Field(min_length=1)]


class Dense(_Model):
    left: ArmSequence
    right: ArmSequence


class KeyposeSet(_Model):
    left: ArmSequence
    right: ArmSequence
    index: list[Annotated[int, Field(ge=0)]] = Field(description="dense step of each keypose")


class Box(_Model):
    type: Literal["box"]
    size: Annotated[list[Size], Field(min_length=3, max_length=3)]


class Cylinder(_Model):
    type: Literal["cylinder"]
    radius: Size
    length: Size


class Sphere(_Model):
    type: Literal["sphere"]
    radius: Size


class SceneObject(_Model):
    name: Annotated[str, Field(min_length=1)]
    shape: Annotated[Box | Cylinder | Sphere, Field(discriminator="type")]
    pose: Pose


class Held(_Model):
    left: str | None = None
    right: str | None = None


class Scene(_Model):
    objects: list[SceneObject] = []
    held: Held = Held()
    attached: dict[str, str] = Field(
        default={}, description="object name -> the object it is rigidly fixed to (the parts of one body move "
                                "together when any of them is held)")


class Proposal(_Model):
    """rotri-proposal/1: what a policy sends."""

    format: Literal["rotri-proposal/1"]
    robot: Literal["dual_xarm6"] = "dual_xarm6"
    state: State
    dense: Dense
    dt: Annotated[float, Field(ge=DT_MIN_S, le=DT_MAX_S, allow_inf_nan=False,
                               description="nominal time between dense steps [s]")] | None = None
    keyposes: KeyposeSet | None = None
    scene: Scene | None = None
    object: str | None = None
    rotri: list[Annotated[list[Coord], Field(min_length=21, max_length=21)]] | None = None
    pointflow: list[list[Annotated[list[Coord], Field(min_length=3, max_length=3)]]] | None = None


class Where(_Model):
    step: int | None = None
    substep: int | None = None
    pair: list[str] | None = None
    arm: str | None = None


class Check(_Model):
    name: str
    passed: bool
    worst: float | None = None
    unit: str | None = None
    where: dict[str, Any] | None = None
    margin: float | None = None


class Report(_Model):
    """rotri-report/1: the checker's verdict."""

    format: Literal["rotri-report/1"]
    feasible: bool
    checks: list[Check]
    near_misses: list[dict[str, Any]] = []
    reason_code: str | None = Field(None, description="set when no verdict could be reached: budget_exceeded "
                                                      "(the checks did not finish within the budget)")
    reason: str | None = Field(None, description="a sentence with reason_code")


class Plan(_Model):
    """rotri-plan/1: what the executor returns."""

    format: Literal["rotri-plan/1"]
    status: Literal["unchanged", "projected", "replanned", "infeasible"]
    reason: str | None = None
    reason_code: str | None = None
    rate_hz: float | None = None
    t: list[float]
    q: list[list[float]]
    qd: list[list[float]]
    qdd: list[list[float]]
    gripper: list[list[float]]
    report_before: Report | None = None
    report_after: Report | None = None
    timings_ms: dict[str, float] = {}
    start_anchored: dict | None = Field(
        None, description="set when the proposal's first sample was not the measured state: the state was "
                          "prepended as sample 0 (pos_mm, rot_deg per arm; gripper_changes)")
    retimed: dict | None = Field(
        None, description="set when the first timed trajectory failed the final check and the path was timed "
                          "again closer to the checked path (failed, passed: whether that second timing passed "
                          "and is the plan's, path_deviation, retimed_deviation, path_tolerance; rad)")
    deferred_release: dict | None = Field(
        None, description="set when the plan ends at a release into the other gripper's grasp made in this same "
                          "plan (not yet measured): step, arm (letting go), object, receiver, received_at; the "
                          "releasing gripper stays closed and the next plan, from the measured state, lets go")


class Health(_Model):
    status: Literal["ok"]
    version: str
    busy: int = Field(description="planning workers running a job (including one past its budget, until killed)")
    workers: int | None = Field(None, description="planning workers configured")
    starting: int | None = Field(None, description="workers starting or being replaced")
    waiting: int | None = Field(None, description="requests waiting for a free worker")
    restarts: int | None = Field(None, description="workers replaced since the start (died, killed late or "
                                                   "above the memory limit)")


class ErrorItem(_Model):
    loc: list[str | int] = Field(description="path of the failing field")
    field: str = Field(description="the same path, dotted: dense.left.pose[3][2]; body for the body as a whole")
    msg: str


class ErrorBody(_Model):
    """What every refusal (401, 413, 422, 503) answers."""

    detail: list[ErrorItem]


class RobotInfo(_Model):
    name: str
    joint_names: list[str]
    lower: list[float]
    upper: list[float]
    velocity: list[float]
    frames: list[str]
    tcp_frames: list[str]


SCHEMAS = {"proposal": Proposal, "plan": Plan, "report": Report}
SCHEMA_DIR = Path(__file__).resolve().parent.parent / "schemas"


def schema_text(name: str) -> str:
    model = SCHEMAS[name]
    schema = model.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["$id"] = f"rotri-{name}-1.schema.json"
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def main() -> None:
    SCHEMA_DIR.mkdir(exist_ok=True)
    for name in SCHEMAS:
        path = SCHEMA_DIR / f"rotri-{name}-1.schema.json"
        path.write_text(schema_text(name))
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
