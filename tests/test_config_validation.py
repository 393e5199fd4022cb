"""One validation helper for every config, and one name per concept in the executor's config."""

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.backends.mujoco_sim import MujocoConfig
from rotri_exec.backends.sim import SimConfig
from rotri_exec.checks import CheckConfig
from rotri_exec.config import RENAMED, SUBCONFIGS, ExecutorConfig
from rotri_exec.exceptions import ConfigError
from rotri_exec.geometry.config import GeometryConfig
from rotri_exec.ik import IKConfig
from rotri_exec.planning import PlannerConfig
from rotri_exec.projection import ProjectionConfig
from rotri_exec.tasks.world import WorldConfig
from rotri_exec.timing import TimingConfig
from rotri_exec.validation import require

ROOT = Path(__file__).resolve().parents[1]


@dataclasses.dataclass
class Probe:
    a: object = 1.0
    n: object = 1


@pytest.mark.parametrize("value, ok", [(0.5, True), (np.float64(0.5), True), (np.float32(2.0), True), (3, True),
                                       (0.0, False), (-1.0, False), (math.nan, False), (math.inf, False),
                                       (True, False), ("1.0", False), (None, False)])
def test_positive_means_a_finite_real_above_zero(value, ok):
    if ok:
        require(Probe(a=value), positive=("a",))
    else:
        with pytest.raises(ConfigError, match=re.escape(f"Probe: `a` must be > 0. Got {value}")):
            require(Probe(a=value), positive=("a",))


def test_the_other_rules_and_the_first_failing_field_is_named():
    require(Probe(a=0.0, n=1), non_negative=("a",), at_least_one=("n",))
    with pytest.raises(ConfigError, match=r"Probe: `n` must be an integer >= 1. Got 1.0"):
        require(Probe(n=1.0), at_least_one=("n",))
    with pytest.raises(ConfigError, match=r"Probe: `n` must be an integer >= 1. Got True"):
        require(Probe(n=True), at_least_one=("n",))
    with pytest.raises(ConfigError, match=r"`a` must be in \(0, 1\). Got 1.0"):
        require(Probe(a=1.0), unit=("a",))
    with pytest.raises(ConfigError, match="`a` must be >= 0"):  # the first rule's field first
        require(Probe(a=-1.0, n=0), non_negative=("a",), at_least_one=("n",))


@pytest.mark.parametrize("cls, field, bad", [
    (CheckConfig, "swept_resolution", 0.0), (CheckConfig, "near_miss_distance", -0.01),
    (CheckConfig, "grasp_threshold", 1.0), (CheckConfig, "max_substeps", 0),
    (ProjectionConfig, "clearance", math.nan), (ProjectionConfig, "object_clearance", -1e-3),
    (ProjectionConfig, "swept_resolution", 0.0), (ProjectionConfig, "max_iterations", 0),
    (PlannerConfig, "clearance", -0.01), (PlannerConfig, "swept_resolution", 0.0), (PlannerConfig, "attempts", 0),
    (TimingConfig, "path_tolerance", 0.0), (IKConfig, "pos_tol", 0.0), (GeometryConfig, "contact_tol", -1e-3),
    (WorldConfig, "tilt_limit", 0.0), (SimConfig, "finger_slack", math.inf), (MujocoConfig, "release_samples", 0),
    (ExecutorConfig, "budget_s", 0.0), (ExecutorConfig, "max_steps", 0), (ExecutorConfig, "bridge_step", -0.1),
])
def test_every_config_refuses_a_bad_value_naming_its_class_and_field(cls, field, bad):
    with pytest.raises(ConfigError, match=rf"{cls.__name__}: `{field}` must be"):
        cls(**{field: bad})


def test_no_copy_of_the_range_loop_is_left():
    """The loop ``for name in (...): v = getattr(self, name); if not ...: raise ConfigError`` is
    :func:`require` now, everywhere in the package."""
    loop = re.compile(r"for name in \([^)]*\):\s*\n(?:[^\n]*\n){0,3}?[^\n]*raise ConfigError")
    found = [str(f.relative_to(ROOT)) for f in (ROOT / "rotri_exec").rglob("*.py") if loop.search(f.read_text())]
    assert found == []


def test_the_executor_config_is_typed_and_its_sub_configs_are_the_stages_own():
    cfg = ExecutorConfig()
    types = {"ik": IKConfig, "checks": CheckConfig, "projection": ProjectionConfig, "planning": PlannerConfig,
             "timing": TimingConfig}
    assert set(types) == set(SUBCONFIGS)
    for key, t in types.items():
        assert type(getattr(cfg, key)) is t
        assert {f.name: f.type for f in dataclasses.fields(ExecutorConfig)}[key] == t.__name__


def test_one_name_per_concept_and_an_old_key_is_refused_with_the_new_one():
    cfg = ExecutorConfig.from_dict({"checks": {"swept_resolution": 0.002, "near_miss_distance": 0.02},
                                    "projection": {"clearance": 0.005, "object_clearance": 1e-3,
                                                   "limit_clearance": 2e-3, "swept_resolution": 0.004},
                                    "planning": {"clearance": 0.02, "swept_resolution": 0.003},
                                    "timing": {"limit_headroom": 0.01}})
    assert (cfg.checks.swept_resolution, cfg.projection.swept_resolution, cfg.planning.swept_resolution) == \
        (0.002, 0.004, 0.003)
    assert (cfg.projection.clearance, cfg.planning.clearance, cfg.checks.near_miss_distance) == (0.005, 0.02, 0.02)
    assert cfg.timing.limit_headroom == 0.01 and cfg.projection.limit_clearance == 2e-3
    for key, renamed in RENAMED.items():
        fields = {f.name for f in dataclasses.fields(getattr(cfg, key))}
        for old, new in renamed.items():
            assert old not in fields and new in fields
            with pytest.raises(ConfigError, match=re.escape(f"`{key}.{old}` was renamed: use `{key}.{new}`")):
                ExecutorConfig.from_dict({key: {old: 0.01}})
    # no config keeps a field called plain `margin` or `resolution`
    for key in SUBCONFIGS:
        assert not {"margin", "resolution"} & {f.name for f in dataclasses.fields(getattr(cfg, key))}
