"""Recovery demonstrations: the first grasp misses on purpose (the world holds nothing for the
missing arm), the expert opens, backs off to where the grasp began and grasps again exactly, and
the episode still succeeds; reproducible per seed; the miss is where it was drawn."""

import numpy as np
import pytest

from rotri_exec.exceptions import ConfigError
from rotri_exec.spatial import quat_rotate
from rotri_exec.tasks import get_task
from rotri_exec.tasks.base import Segment
from rotri_exec.tasks.dataset import GenerateConfig
from rotri_exec.tasks.expert import make_planner, run_expert
from rotri_exec.tasks.recovery import MissedGrasp, closing_arms, recovery_segments

POSE = np.tile([0.4, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0], (2, 1))


@pytest.mark.parametrize("kw", [{"rate": 1.5}, {"rate": -0.1}, {"back": (0.02, 0.01)}, {"back": (0.0, 0.01)},
                                {"lateral": float("nan")}, {"both": 2.0}])
def test_bad_settings_are_config_errors(kw):
    with pytest.raises(ConfigError):
        MissedGrasp(**kw)


def test_generate_config_carries_the_rate():
    with pytest.raises(ConfigError, match="miss_rate"):
        GenerateConfig(miss_rate=1.2)
    assert GenerateConfig(miss_rate=0.3).recovery == MissedGrasp(0.3)
    assert not GenerateConfig().recovery.active


def test_draws_follow_the_rate_and_the_ranges():
    m = MissedGrasp(rate=0.3)
    draws = [m.draw(s) for s in range(2000)]
    hits = [d for d in draws if d is not None]
    assert 0.25 < len(hits) / len(draws) < 0.35
    assert all(d.arms.any() for d in hits)
    both = np.mean([d.arms.all() for d in hits])
    assert 0.13 < both < 0.27  # MissedGrasp.both = 0.2
    back = np.concatenate([d.back for d in hits])
    assert back.min() >= m.back[0] and back.max() <= m.back[1]
    assert np.abs(np.concatenate([d.lateral for d in hits])).max() <= m.lateral
    assert MissedGrasp(0.0).draw(5) is None
    s = next(i for i, d in enumerate(draws) if d is not None)
    a, b = m.draw(s), m.draw(s)  # the same seed, the same miss
    assert all(np.array_equal(getattr(a, f), getattr(b, f)) for f in ("arms", "back", "lateral"))


def test_apply_moves_only_missing_closing_arms_back_along_their_approach():
    miss = MissedGrasp(rate=1.0, both=1.0).draw(0)
    t = miss.apply(POSE, np.array([True, False]))
    assert np.array_equal(t[1], POSE[1]) and np.array_equal(t[:, 3:], POSE[:, 3:])
    z = quat_rotate(POSE[0, 3:], np.array([0.0, 0.0, 1.0]))
    assert np.isclose((t[0, :3] - POSE[0, :3]) @ z, -miss.back[0])


def test_closing_arms_needs_a_grasp_on_an_allowed_body():
    grasp = Segment("grasp", POSE, (0.0, 1.0), allow=("tray",))
    assert closing_arms(grasp, np.ones(2)).tolist() == [True, False]
    assert closing_arms(grasp, np.array([0.0, 1.0])).tolist() == [False, False]  # already closed
    assert not closing_arms(Segment("close", POSE, (0.0, 0.0)), np.ones(2)).any()  # nothing to grasp
    segs = recovery_segments(grasp, POSE + 0.1, POSE, np.array([True, False]), np.ones(2))
    assert [s.name for s in segs] == ["recover_open", "recover_retreat", "grasp"]
    assert segs[0].gripper == (1.0, 1.0) and np.array_equal(segs[1].target, POSE + 0.1) and segs[2] is grasp


@pytest.fixture(scope="module")
def tray_recovery(dual_model):
    planner = make_planner(dual_model, "executor")
    task = get_task("lift_tray")
    inst = task.sample(3)
    m = MissedGrasp(rate=1.0)
    exact = run_expert(task, inst, dual_model, planner)
    rec = run_expert(task, inst, dual_model, planner, recovery=m)
    again = run_expert(task, inst, dual_model, planner, recovery=m)
    return exact, rec, again, m.draw(3)


def test_missed_grasp_is_recovered_and_the_episode_succeeds(tray_recovery):
    exact, rec, _, miss = tray_recovery
    assert exact.success and rec.success, rec.reason
    assert rec.segment_names == ["pregrasp", "grasp", "recover_open", "recover_retreat", "grasp", "lift"]
    assert "(missed grasp)" in rec.segment_plans[1]
    k = rec.script_keyposes
    # at the missed grasp the missing arm closed beside its site: the world held nothing for it,
    # and it stopped short of the exact grasp by the drawn distance (0.2 mm: the IK tolerance)
    for a, arm in enumerate(("left", "right")):
        if miss.arms[a]:
            assert rec.held[arm][k[1]] is None
            gap = np.linalg.norm(rec.tcp[k[1], a, :3] - exact.tcp[exact.script_keyposes[1], a, :3])
            assert abs(gap - np.hypot(miss.back[a], miss.lateral[a])) < 5e-4
    # the recovery opened both grippers, went back to the pre-grasp, and the repeated grasp is exact
    assert np.all(rec.gripper[k[2]] > 0.5)
    assert np.allclose(rec.tcp[k[3], :, :3], exact.tcp[exact.script_keyposes[0], :, :3], atol=5e-4)
    assert np.allclose(rec.tcp[k[4], :, :3], exact.tcp[exact.script_keyposes[1], :, :3], atol=5e-4)
    assert rec.held["left"][k[4] + 1] == rec.held["right"][k[4] + 1] == "tray"
    # training starts after the deliberate miss (the first frame with its gripper command closed)
    assert exact.imitate_from == 0 and rec.imitate_from == k[1] + 1
    assert np.all(rec.gripper[rec.imitate_from] < 0.5)


def test_recovery_is_reproducible_per_seed(tray_recovery):
    _, rec, again, _ = tray_recovery
    assert np.array_equal(rec.q, again.q) and rec.script_keyposes == again.script_keyposes
