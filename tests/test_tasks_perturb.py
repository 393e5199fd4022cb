"""DART-style perturbed demonstrations: only free-space approach waypoints move, within the
clip bound, reproducibly per seed; grasps and lifts stay exact and the expert still succeeds."""

import numpy as np
import pytest

from rotri_exec.exceptions import ConfigError
from rotri_exec.spatial import rotation_angle
from rotri_exec.tasks import get_task
from rotri_exec.tasks.base import Segment
from rotri_exec.tasks.dataset import GenerateConfig
from rotri_exec.tasks.expert import make_planner, run_expert
from rotri_exec.tasks.perturb import Perturbation, is_free_approach, perturbation_rng

POSE = np.tile([0.4, 0.1, 0.2, 0.0, 0.0, 0.0, 1.0], (2, 1))


@pytest.mark.parametrize("kw", [{"pos_std": -0.01}, {"rot_std": float("nan")}, {"clip": 0.0}])
def test_bad_noise_levels_are_config_errors(kw):
    with pytest.raises(ConfigError):
        Perturbation(**kw)


def test_generate_config_validates_its_noise_levels():
    with pytest.raises(ConfigError, match="pos_std"):
        GenerateConfig(perturb_pos=-0.01)
    assert GenerateConfig(perturb_pos=0.01, perturb_rot=0.04).perturbation == Perturbation(0.01, 0.04)
    assert not GenerateConfig().perturbation.active


def test_offsets_respect_the_clip_bound_and_apply_moves_by_them():
    p = Perturbation(0.01, 0.04, clip=1.5)
    rng = np.random.default_rng(0)
    dp, dw = zip(*(p.offsets(rng) for _ in range(500)))
    dp, dw = np.array(dp), np.array(dw)
    assert np.abs(dp).max() <= 0.015 + 1e-12 and np.abs(dw).max() <= 0.06 + 1e-12
    assert 0.006 < dp.std() < 0.01  # a clipped N(0, 1 cm): the draws are really spread
    # apply(): each arm's position moves by its dp, its rotation by |dw| (same generator state)
    t = p.apply(POSE, np.random.default_rng(7))
    dp1, dw1 = p.offsets(np.random.default_rng(7))
    assert np.allclose(t[:, :3] - POSE[:, :3], dp1, atol=1e-12)
    assert np.allclose(rotation_angle(t[:, 3:], POSE[:, 3:]), np.linalg.norm(dw1, axis=1), atol=1e-9)
    assert np.allclose(np.linalg.norm(t[:, 3:], axis=1), 1.0)


def test_only_open_unheld_straight_motions_are_free_approaches():
    approach = Segment("pregrasp", POSE, (1.0, 1.0))
    grasp = Segment("grasp", POSE, (0.0, 1.0))
    along = Segment("path", POSE, (1.0, 1.0), path=lambda s: np.repeat(POSE[None], len(s), 0))
    assert is_free_approach(approach, np.ones(2), holding=False)
    assert not is_free_approach(approach, np.ones(2), holding=True)
    assert not is_free_approach(approach, np.array([1.0, 0.0]), holding=False)  # one gripper closed before
    assert not is_free_approach(grasp, np.ones(2), holding=False)  # closes after
    assert not is_free_approach(along, np.ones(2), holding=False)  # a scripted path is kept


@pytest.fixture(scope="module")
def tray_rollouts(dual_model):
    planner = make_planner(dual_model, "executor")
    task = get_task("lift_tray")
    inst = task.sample(3)
    exact = run_expert(task, inst, dual_model, planner)
    p = Perturbation(0.01, 0.04)
    noisy = run_expert(task, inst, dual_model, planner, perturb=p)
    again = run_expert(task, inst, dual_model, planner, perturb=p)
    return exact, noisy, again, p


def test_perturbed_expert_moves_the_pregrasp_only_and_still_succeeds(tray_rollouts):
    exact, noisy, _, p = tray_rollouts
    assert exact.success and noisy.success, noisy.reason
    assert exact.segment_names == noisy.segment_names == ["pregrasp", "grasp", "lift"]
    ke, kn = exact.script_keyposes, noisy.script_keyposes
    # the pre-grasp waypoint moved by the expected draw (the perturbation's own generator)
    dp, dw = p.offsets(perturbation_rng(3))
    assert np.allclose(noisy.tcp[kn[0], :, :3] - exact.tcp[ke[0], :, :3], dp, atol=2e-4)
    assert np.allclose(rotation_angle(noisy.tcp[kn[0], :, 3:], exact.tcp[ke[0], :, 3:]), np.linalg.norm(dw, axis=1),
                       atol=2e-3)
    assert np.linalg.norm(dp, axis=1).min() > 1e-3
    # grasp and lift are the script's own (TCP positions to 0.2 mm, the IK tolerance)
    for i in (1, 2):
        assert np.allclose(noisy.tcp[kn[i], :, :3], exact.tcp[ke[i], :, :3], atol=2e-4)
    assert "(perturbed waypoint)" in noisy.segment_plans[0]
    assert not any("perturbed" in s for s in noisy.segment_plans[1:])


def test_perturbed_expert_is_reproducible_per_seed(tray_rollouts):
    _, noisy, again, _ = tray_rollouts
    assert np.array_equal(noisy.q, again.q) and noisy.script_keyposes == again.script_keyposes
