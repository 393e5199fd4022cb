"""Scripted experts: success on seeded episodes, motions within the limits, keyposes recovered.

The fast tests run 2 seeds per task; ``-m slow`` runs 50 seeds per task (goal: >= 95% success).
"""

import numpy as np
import pytest
from hard_cases.helpers import drawer_held_by_right

from rotri_exec.ik import tcp_poses
from rotri_exec.tasks import get_task, task_names
from rotri_exec.tasks.base import Coordination
from rotri_exec.tasks.executor_backend import world_scene
from rotri_exec.tasks.expert import make_planner, run_expert
from rotri_exec.tasks.keyposes import discover_keyposes, match_keyposes
from rotri_exec.tasks.motion import MotionConfig
from rotri_exec.tasks.world import World

TASKS = ("handover_item", "lift_ball", "lift_lid", "lift_tray", "push_buttons", "put_item_in_drawer")


@pytest.fixture(scope="module")
def planner(dual_model):
    """The project's Executor plans every segment (IK, checks, projection, fallback, TOPPRA)."""
    return make_planner(dual_model, "executor")


@pytest.fixture(scope="module")
def chain(dual_model):
    return make_planner(dual_model, "chain")


def test_registry_covers_the_three_coordination_types():
    assert set(task_names()) == set(TASKS)
    kinds = {get_task(n).coordination for n in TASKS}
    assert kinds == set(Coordination)
    for n in TASKS:
        t = get_task(n)
        inst = t.sample(3)
        assert inst.instruction in t.phrasings and len(t.phrasings) >= 3
        assert set(t.primary) <= set(inst.bodies)
        for name, b in inst.bodies.items():
            assert b.parts[0].name == name  # the main part carries the body's name (held indices)


def test_sampling_is_seeded_and_randomised():
    t = get_task("lift_tray")
    a, b, c = t.sample(5), t.sample(5), t.sample(6)
    assert np.array_equal(a.bodies["tray"].pose, b.bodies["tray"].pose) and a.params == b.params
    assert not np.array_equal(a.bodies["tray"].pose, c.bodies["tray"].pose)


def check_rollout(model, r, cfg: MotionConfig):
    assert r.success, r.reason
    # recorded joint speeds within the planning limit (TOPPRA bound, slowed to whole periods;
    # the executor accepts samples within its limit tolerance (0.5%); seen here: 2e-6 relative)
    assert np.abs(r.qd).max() <= cfg.velocity * (1 + 1e-3)
    assert np.all(model.within_limits(r.q))
    # TCPs recorded are the FK of the recorded joints
    assert np.allclose(tcp_poses(model, r.q)[..., :3], r.tcp[..., :3], atol=1e-9)
    # the heuristic finds exactly the script's keyposes
    k = discover_keyposes(r.qd, r.gripper)
    m = match_keyposes(k, r.script_keyposes, tol=0)
    return m


@pytest.mark.parametrize("name", TASKS)
def test_expert_succeeds_on_a_few_seeds(name, dual_model, planner):
    task = get_task(name)
    for seed in (0, 1):
        r = run_expert(task, task.sample(seed), dual_model, planner)
        m = check_rollout(dual_model, r, planner.cfg)
        assert m.precision >= 0.9 and m.recall >= 0.9, m


@pytest.mark.parametrize("name", ["lift_tray", "handover_item"])
def test_plain_chain_backend_gives_the_same_kind_of_demo(name, dual_model, chain):
    task = get_task(name)
    r = run_expert(task, task.sample(0), dual_model, chain)
    m = check_rollout(dual_model, r, chain.cfg)
    assert m.precision == 1.0 and m.recall == 1.0


def test_executor_scene_holds_the_grasped_part_attaches_the_others_and_omits_riders(dual_model):
    task = get_task("lift_tray")
    inst = task.sample(0)
    w = World(task, inst.bodies)
    tray = w.bodies["tray"]
    grasp = np.stack([tray.site_pose("end_left"), tray.site_pose("end_right")])
    w.step(grasp, np.ones(2))
    w.step(grasp, np.zeros(2))
    sc = world_scene(w)
    assert sc.held == {"left": "tray", "right": "tray"} and "item" not in sc.names and "stand" in sc.names
    w, sc, _ = drawer_held_by_right(dual_model)
    assert sc.held["right"] == "drawer_handle" and "cabinet" in sc.names
    # every part of the held drawer is in the scene, attached to its first part; the static cabinet is not
    drawer_parts = {p.name for p in w.bodies["drawer"].parts}
    assert drawer_parts <= set(sc.names) and sc.rigid_group("drawer_handle") == drawer_parts - {"drawer_handle"}
    assert sc.attached["drawer_front"] == "drawer" and not set(sc.attached) & {"cabinet", "cabinet_back"}


def test_an_expert_that_skips_the_hold_fails(dual_model, planner):
    """lift_lid without the left arm's hold: the stuck lid lifts the jar, which falls."""
    task = get_task("lift_lid")
    inst = task.sample(0)
    original = task.expert

    def no_hold(inst, world):
        for seg in original(inst, world):
            if seg.name.startswith("left"):
                continue
            from dataclasses import replace

            home_left = world.tcp[0].copy()
            target = seg.target.copy()
            target[0] = home_left
            yield replace(seg, target=target, gripper=(1.0, seg.gripper[1]))

    task.expert = no_hold
    r = run_expert(task, inst, dual_model, planner)
    assert not r.success and "fell" in r.reason


@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_expert_succeeds_on_50_seeds(name, dual_model, planner):
    task = get_task(name)
    ok, P, R = 0, [], []
    for seed in range(50):
        r = run_expert(task, task.sample(seed), dual_model, planner)
        ok += r.success
        if r.success:
            m = check_rollout(dual_model, r, planner.cfg)
            P.append(m.precision)
            R.append(m.recall)
    assert ok >= 48, f"{name}: {ok}/50"
    assert np.mean(P) >= 0.9 and np.mean(R) >= 0.9
