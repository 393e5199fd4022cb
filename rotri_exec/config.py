"""One validated configuration for the whole executor, loadable from YAML.

The YAML holds limits, tolerances, resolutions, rates and budgets only (style.md: configs
are dataclasses; YAML holds data). Example (every key optional)::

    checks:   {swept_resolution: 0.005, near_miss_distance: 0.01}
    timing:   {velocity: 2.14, acceleration: 10.0, rate_hz: 100}
    ik:       {pos_tol: 1.0e-4, rot_tol: 1.0e-3}
    projection: {max_iterations: 10, clearance: 0.01}
    planning: {attempts: 3, clearance: 0.01}
    budget_s: 5.0

One name per concept across the stages: ``swept_resolution`` (the most a point moves between
two checked configurations [m]), ``clearance`` (the distance a stage keeps from a collision [m]),
``near_miss_distance`` (a passing check closer than this is reported [m]). A key under an older
name (:data:`RENAMED`) is refused with the name to use.

The OMPL fallback has no budget of its own: it gets what is left of ``budget_s``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from rotri_exec.checks.config import CheckConfig
from rotri_exec.exceptions import ConfigError
from rotri_exec.ik import IKConfig
from rotri_exec.planning.config import PlannerConfig
from rotri_exec.projection.config import ProjectionConfig
from rotri_exec.timing.config import TimingConfig
from rotri_exec.validation import require

SUBCONFIGS = ("ik", "checks", "projection", "planning", "timing")
# sub-config -> {old key: the key that replaced it}: an old key is refused with its new name
RENAMED = {
    "checks": {"resolution": "swept_resolution", "margin": "near_miss_distance"},
    "projection": {"margin": "clearance", "object_margin": "object_clearance", "limit_margin": "limit_clearance"},
    "planning": {"margin": "clearance"},
    "timing": {"limit_margin": "limit_headroom"},
}


@dataclass(frozen=True)
class ExecutorConfig:
    """Configuration of :class:`rotri_exec.pipeline.Executor`.

    Attributes:
        ik, checks, projection, planning, timing: the stages' own configs.
        budget_s: wall-clock budget for one plan [s]; the fallback planner gets what is left.
        max_steps: longest accepted dense trajectory.
        workspace_radius: a target farther than this from its arm's shoulder is bad input [m].
        replan: allow the OMPL fallback.
        anchor_start: plan from the measured state: a proposal whose first sample is not the
            state gets the state prepended as sample 0 (:mod:`rotri_exec.anchor`), so the move
            to the first target is checked and timed and the plan starts at the measured joints.
        bridge_step, bridge_rot: with ``anchor_start``, a first target farther than this from
            the state [m] (or turned more [rad]) gets interpolated samples on the way so that no
            TCP moves more per step (:func:`rotri_exec.anchor.anchor_at_state`); 0 turns it off.
        retime_tolerance: when the timed trajectory fails the final check, it is timed once more
            with this ``path_tolerance`` [rad] (the spline then follows the checked
            piecewise-linear path closer: densified where it leaves it by more) and checked
            again; 0 turns it off. Used only where it is below ``timing.path_tolerance``, and
            not once the plan's ``budget_s`` is spent.
        confirm_handover: a gripper lets go of an object into the other gripper's hold only when
            that hold is measured (``Scene.held`` at the start): a plan in which the receiving
            gripper closes and the holding one opens later ends at the release step with the
            holding gripper still closed (``Plan.details["deferred_release"]``); the next plan,
            from the measured state, lets go. Without it a grasp the checker sees (the object
            between the pads) but the world does not make (off its grasp site) drops the object.
    """

    ik: IKConfig = field(default_factory=IKConfig)
    checks: CheckConfig = field(default_factory=CheckConfig)
    projection: ProjectionConfig = field(default_factory=ProjectionConfig)
    planning: PlannerConfig = field(default_factory=PlannerConfig)
    timing: TimingConfig = field(default_factory=TimingConfig)
    budget_s: float = 5.0
    max_steps: int = 2000
    workspace_radius: float = 1.0
    replan: bool = True
    anchor_start: bool = True
    bridge_step: float = 0.02
    bridge_rot: float = 0.2
    retime_tolerance: float = 0.0025
    confirm_handover: bool = True

    def __post_init__(self):
        require(self, positive=("budget_s", "workspace_radius"), non_negative=("bridge_step", "bridge_rot",
                                                                                  "retime_tolerance"),
                at_least_one=("max_steps",))

    @classmethod
    def from_dict(cls, d: dict | None) -> ExecutorConfig:
        d = dict(d or {})
        base = cls()
        kwargs: dict[str, Any] = {}
        for key in SUBCONFIGS:
            if key in d:
                sub = d.pop(key) or {}
                if not isinstance(sub, dict):
                    raise ConfigError(f"`{key}` must be a mapping. Got {sub!r}")
                for old, new in RENAMED.get(key, {}).items():
                    if old in sub:
                        raise ConfigError(f"`{key}.{old}` was renamed: use `{key}.{new}`")
                default = getattr(base, key)
                names = {f.name for f in dataclasses.fields(default) if f.init}
                unknown = set(sub) - names
                if unknown:
                    raise ConfigError(f"unknown keys in `{key}`: {sorted(unknown)}; valid: {sorted(names)}")
                kwargs[key] = dataclasses.replace(default, **sub)
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = set(d) - names
        if unknown:
            raise ConfigError(f"unknown config keys {sorted(unknown)}; valid: {sorted(names)}")
        kwargs.update(d)
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path: str | Path) -> ExecutorConfig:
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ConfigError(f"cannot read config {path}: {exc}") from exc
        return cls.from_dict(data)
