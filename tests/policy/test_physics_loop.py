"""The closed loop in MuJoCo physics (EvalConfig(world="mujoco")): the scripted experts' plans,
executed by MujocoSim in the task's MJCF scene, judged by the tasks' own success predicates on
the physics state."""

from __future__ import annotations

import pytest

pytest.importorskip("mujoco")

from policy.evaluation.loop import ClosedLoop, EvalConfig
from policy.evaluation.run import EXPERT, evaluate, make_policy
from rotri_exec.exceptions import ConfigError
from rotri_exec.tasks.physics_world import PhysicsWorld
from rotri_exec.tasks.registry import get_task


@pytest.fixture(scope="module")
def expert():
    return make_policy(EXPERT)


@pytest.mark.parametrize("task", ["lift_tray", "put_item_in_drawer", "push_buttons", "lift_lid",
                                  "handover_item"])
def test_the_expert_succeeds_in_physics_without_collision(dual_model, expert, task):
    loop = ClosedLoop(get_task(task), dual_model, EvalConfig(world="mujoco"))
    res = loop.run_episode(expert, 1000)
    assert res.success, res.reason
    executed = [d for d in res.decisions if d.executed_samples]
    assert executed and not any(d.executed_collision for d in executed)
    assert not any(d.world_drop for d in executed)
    assert max(d.tracking_mm for d in executed) < 2.0  # the servo tracks the timed plans within 2 mm


def test_a_fingertip_on_a_button_is_no_grasp(dual_model, expert):
    loop = ClosedLoop(get_task("push_buttons"), dual_model, EvalConfig(world="mujoco"))
    res = loop.run_episode(expert, 1001)
    events = [e for d in res.decisions for e in d.events]
    assert res.success and any(e.startswith("pressed") for e in events)
    assert not any(e.startswith("grasp") for e in events), events


def test_the_physics_world_reads_riders_and_holds_from_contacts(dual_model):
    task = get_task("lift_tray")
    world = PhysicsWorld(task, task.sample(3), dual_model)
    assert world.riders["item"][0] == "tray"  # the item rests on the tray
    assert world.holders("tray") == () and world.held_by("left") is None
    assert not task.success(world)
    world.close()


def test_eval_records_the_world_and_the_engine(dual_model, tmp_path):
    import json

    res = evaluate("lift_tray", None, 1, 1000, EvalConfig(world="mujoco"), out=tmp_path)
    doc = json.loads((tmp_path / "eval_lift_tray_executor_mujoco.json").read_text())
    assert doc["world"]["name"] == "mujoco" and doc["world"]["mujoco"]
    assert res["metrics"]["successes"] == 1 and res["metrics"]["executed_collisions"] == 0
    with pytest.raises(ConfigError):
        EvalConfig(world="bullet")


def test_a_mujoco_twin_follows_the_kinematic_plans_and_is_judged_apart(dual_model, expert):
    loop = ClosedLoop(get_task("lift_tray"), dual_model, EvalConfig(twin_mujoco=True))
    res = loop.run_episode(expert, 1000)
    assert res.success and res.twin == {"world": "mujoco", "success": True, "reason": res.twin["reason"],
                                        "refused": None}
    assert "tray lifted" in res.twin["reason"]
    from policy.evaluation.metrics import summarize

    m = summarize([res])
    assert m["twin_successes"] == 1 and m["twin_disagreements"] == 0
    with pytest.raises(ConfigError):
        EvalConfig(world="mujoco", twin_mujoco=True)
