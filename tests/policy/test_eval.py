"""The closed-loop evaluation: the loop loses nothing, the executor stops collisions, counts add up."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from policy.evaluation.convert import hold_index
from policy.evaluation.loop import (
    ClosedLoop,
    EpisodeStatus,
    EvalConfig,
    Outcome,
    cut_at_keypose,
    debounce_grippers,
    event_text,
    grippers_from_keyposes,
)
from policy.evaluation.metrics import summarize
from policy.evaluation.policies import ExpertReplayPolicy
from policy.evaluation.checkpoints import shipped_checkpoints
from rotri_exec.exceptions import ConfigError, InvalidInput
from rotri_exec.ik import tcp_poses
from rotri_exec.tasks.registry import get_task, task_names
from rotri_exec.types import ArmTrajectory, Keyposes, Proposal, RobotStateIn

SHIPPED = Path(__file__).resolve().parents[2] / "policy" / "checkpoints" / "tiny"


def _proposal(T, kp_index):
    pose = np.tile([0.3, 0.2, 0.3, 1.0, 0, 0, 0], (T, 1))
    pose[:, 0] += 0.01 * np.arange(T)
    g = np.linspace(1, 0, T)
    idx = np.asarray(kp_index)
    kp = Keyposes(ArmTrajectory(pose[idx], g[idx]), ArmTrajectory(pose[idx], g[idx]), idx)
    return Proposal(RobotStateIn.create(np.zeros(12)), ArmTrajectory(pose, g), ArmTrajectory(pose.copy(), g), 0.05, kp)


def test_cut_at_first_keypose_after_min_step():
    p = cut_at_keypose(_proposal(10, [1, 4, 8]), min_step=3)
    assert p.T == 5  # dense 0..4, ends on the keypose at index 4
    assert p.keyposes.index.tolist() == [1, 4]
    np.testing.assert_allclose(p.left.pose[-1], _proposal(10, [1, 4, 8]).left.pose[4])
    whole = cut_at_keypose(_proposal(10, [0, 1]), min_step=3)  # no keypose late enough: the whole chunk
    assert whole.T == 10


def _grasp_proposal(T, kp_index, kp_closed, close_at):
    """Open grippers at the start; the dense actions close both at ``close_at``; keypose
    grippers closed where ``kp_closed``."""
    pose = np.tile([0.3, 0.2, 0.3, 1.0, 0, 0, 0], (T, 1))
    pose[:, 0] += 0.01 * np.arange(T)
    g = np.where(np.arange(T) >= close_at, 0.1, 0.9)
    idx = np.asarray(kp_index)
    kg = np.where(np.asarray(kp_closed), 0.0, 1.0)
    kp = Keyposes(ArmTrajectory(pose[idx], kg), ArmTrajectory(pose[idx], kg), idx)
    return Proposal(RobotStateIn.create(np.zeros(12), (1.0, 1.0)), ArmTrajectory(pose, g),
                    ArmTrajectory(pose.copy(), g.copy()), 0.05, kp)


@pytest.mark.parametrize(("close_at", "window", "expected_T"), [
    (10, 0, 8),   # off: the keypose head's index, the gripper never closes in the motion
    (10, 4, 11),  # the dense head closes 3 steps later: the motion ends on its closing sample
    (5, 4, 6),    # ... 2 steps earlier: ends there (a gripper change is a keypose)
    (14, 4, 8),   # beyond the window: the keypose head's index
    (2, 4, 8),    # before min_step: not a decision end
])
def test_cut_follows_the_dense_gripper_change_near_a_grasp_keypose(close_at, window, expected_T):
    p = _grasp_proposal(20, [7, 15], [True, True], close_at)
    c = cut_at_keypose(p, min_step=3, gripper_window=window)
    assert c.T == expected_T
    np.testing.assert_allclose(c.left.pose, p.left.pose[:expected_T])
    if expected_T == close_at + 1:
        assert c.left.gripper[-1] < 0.5 and c.right.gripper[-1] < 0.5 and (c.left.gripper[:-1] > 0.5).all()
    kept = [] if c.keyposes is None else c.keyposes.index.tolist()
    assert kept == [i for i in [7, 15] if i <= expected_T - 1]


def test_cut_ignores_dense_gripper_changes_at_a_keypose_without_one():
    """The keypose keeps the grippers open (a pre-grasp): a dense closing nearby does not move the end."""
    p = _grasp_proposal(20, [7, 15], [False, True], close_at=9)
    assert cut_at_keypose(p, min_step=3, gripper_window=4).T == 8


def test_cut_at_gripper_events_passes_through_waypoints():
    """Keyposes at 5 (open: a pre-grasp waypoint) and 12 (closed: the grasp): the motion runs to
    the grasp; with no gripper event among the keyposes, to the first keypose as before."""
    p = _grasp_proposal(20, [5, 12], [False, True], close_at=12)
    assert cut_at_keypose(p, min_step=3).T == 6
    assert cut_at_keypose(p, min_step=3, gripper_events=True).T == 13
    q = _grasp_proposal(20, [5, 12], [False, False], close_at=30)
    assert cut_at_keypose(q, min_step=3, gripper_events=True).T == 6


def _with_grippers(gl, gr, start):
    T = len(gl)
    pose = np.tile([0.3, 0.2, 0.3, 1.0, 0, 0, 0], (T, 1))
    return Proposal(RobotStateIn.create(np.zeros(12), start), ArmTrajectory(pose, np.asarray(gl, float)),
                    ArmTrajectory(pose.copy(), np.asarray(gr, float)), 0.05)


def test_debounce_filters_blips_and_keeps_lasting_changes():
    # holding (closed at the start): a one-sample "open" at the chunk's start is ignored; the
    # right arm's lasting opening from step 3 takes effect there
    p = _with_grippers([0.93, 0.1, 0.1, 0.2, 0.1, 0.1], [0.1, 0.2, 0.3, 0.9, 0.8, 0.95], (0.0, 0.0))
    d = debounce_grippers(p, 3)
    assert d.left.gripper.tolist() == [0.0] * 6
    assert d.right.gripper.tolist() == [0, 0, 0, 1, 1, 1]
    np.testing.assert_array_equal(d.left.pose, p.left.pose)
    # open at the start: a closing that lasts to the end of the chunk counts even if shorter than n
    q = _with_grippers([0.9, 0.9, 0.9, 0.9, 0.2, 0.3], [0.9, 0.4, 0.9, 0.9, 0.9, 0.9], (1.0, 1.0))
    e = debounce_grippers(q, 3)
    assert e.left.gripper.tolist() == [1, 1, 1, 1, 0, 0]
    assert e.right.gripper.tolist() == [1.0] * 6
    assert debounce_grippers(q, 0) is q


def test_grippers_from_keyposes_switch_at_each_keypose():
    # open at the start; keyposes at 4 (open) and 9 (closed); the dense head's own closing at 12 is replaced
    p = _grasp_proposal(16, [9, 4], [True, False], close_at=12)  # keyposes in any order
    g = grippers_from_keyposes(p)
    expected = [1.0] * 9 + [0.0] * 7
    assert g.left.gripper.tolist() == expected and g.right.gripper.tolist() == expected
    np.testing.assert_array_equal(g.left.pose, p.left.pose)
    # holding, every keypose closed: no sample re-opens, whatever the dense head says
    h = _grasp_proposal(16, [3, 8], [True, True], close_at=20)
    h = Proposal(RobotStateIn.create(np.zeros(12), (0.0, 0.0)), h.left, h.right, h.dt, h.keyposes)
    assert (grippers_from_keyposes(h).left.gripper == 0.0).all()
    bare = _with_grippers([0.9, 0.1], [0.9, 0.9], (1.0, 1.0))
    assert grippers_from_keyposes(bare) is bare


def test_hold_index_is_latest_rendered_frame():
    assert hold_index(np.array([0, 3, 7]), 9).tolist() == [0, 0, 0, 1, 1, 1, 1, 2, 2]
    with pytest.raises(InvalidInput):
        hold_index(np.array([2, 5]), 6)


def test_config_validated():
    with pytest.raises(ConfigError, match="`mode` must be one of"):
        EvalConfig(mode="none")
    with pytest.raises(ConfigError, match="`max_decisions` must be an integer > 0. Got 0"):
        EvalConfig(max_decisions=0)
    with pytest.raises(ConfigError, match="`gripper_debounce` must be an integer >= 0"):
        EvalConfig(gripper_debounce=-1)


@pytest.mark.parametrize("task", task_names())
def test_default_decision_budget_is_about_twice_the_experts_keyposes(dual_model, task):
    """Without ``max_decisions`` the loop takes the task's budget; the expert's keypose-to-keypose
    pieces fit into half of it (a policy may retry about once per keypose)."""
    lp = ClosedLoop(get_task(task), dual_model)
    assert lp.cfg.max_decisions == get_task(task).decision_budget
    pol = ExpertReplayPolicy()
    pol.reset(lp, get_task(task).sample(1000), None)
    n = len(pol.pieces)
    assert 2 * n - 2 <= lp.cfg.max_decisions <= 2 * n + 4, (n, lp.cfg.max_decisions)


class _Still:
    """Proposes holding the measured TCPs for 10 steps: never succeeds, never collides."""

    def reset(self, loop, inst, world):
        self.model = loop.model

    def propose(self, world, q, gripper, scene, k):
        tcp = np.repeat(tcp_poses(self.model, q[None]), 10, 0)
        g = np.repeat(np.asarray(gripper, float)[None], 10, 0)
        return Proposal(RobotStateIn.create(q, gripper), ArmTrajectory.create(tcp[:, 0], g[:, 0]),
                        ArmTrajectory.create(tcp[:, 1], g[:, 1]), 0.05, scene=scene)


def test_an_episode_uses_the_whole_default_budget_and_records_no_events(dual_model):
    lp = ClosedLoop(get_task("handover_item"), dual_model)
    res = lp.run_episode(_Still(), 1000)
    assert res.status is EpisodeStatus.BUDGET
    assert len(res.decisions) == get_task("handover_item").decision_budget == 20
    assert all(d.events == [] and not d.executed_collision for d in res.decisions)


@pytest.fixture(scope="module")
def loop(dual_model):
    return ClosedLoop(get_task("lift_tray"), dual_model)


@pytest.mark.parametrize("task,seed", [("lift_tray", 1000), ("lift_tray", 1001), ("push_buttons", 1000),
                                       ("handover_item", 1000)])
def test_expert_replay_reaches_expert_success(dual_model, task, seed):
    """The expert's own path, proposed keypose by keypose through the loop, succeeds where the
    expert does (the loop -- cutting, planning, executing, resting -- loses nothing)."""
    lp = ClosedLoop(get_task(task), dual_model, EvalConfig(max_decisions=12))
    pol = ExpertReplayPolicy()
    res = lp.run_episode(pol, seed)
    assert pol.expert_success, pol.rollout.reason
    assert res.success == pol.expert_success, res.reason
    assert len(res.decisions) <= len(pol.pieces)  # success may come before the last piece (a retreat)
    assert all(not d.executed_collision for d in res.decisions)
    # the loop's per-decision events are the expert's grasps and releases, in the expert's order
    seen = [e for d in res.decisions for e in d.events if e.split()[0] in ("grasp", "release")]
    expert = [event_text(e) for e in pol.rollout.events if e.kind in ("grasp", "release")]
    assert seen == expert[:len(seen)] and bool(seen) == bool(expert)
    # each decision's trace: the world when the policy was asked, and the proposal's keyposes
    d0 = res.decisions[0].state
    np.testing.assert_allclose(d0["tcp"], tcp_poses(dual_model, dual_model.home[None])[0, :, :3], atol=1e-4)
    assert d0["gripper"] == [1.0, 1.0] and d0["held"] == {"left": None, "right": None}
    for k, d in enumerate(res.decisions):
        a, b = pol.pieces[k]
        assert [kp["index"] for kp in d.keyposes] == [b - a - 1]  # the expert's piece ends at its keypose
        np.testing.assert_allclose(d.keyposes[0]["tcp"], pol.rollout.tcp[b, :, :3], atol=1e-4)
        for e in d.events:  # a grasp in decision k shows as held in decision k + 1's state
            kind, body, arm = (e.split() + [None, None])[:3]
            if kind == "grasp" and k + 1 < len(res.decisions):
                assert res.decisions[k + 1].state["held"][arm] == body


class _DownIntoTable:
    """Both TCPs straight down from home to 4 cm below the table top (a proposal that collides)."""

    def reset(self, loop, inst, world):
        self.model = loop.model

    def propose(self, world, q, gripper, scene, k):
        tcp = tcp_poses(self.model, q[None])[0]
        T = 20
        s = np.linspace(0, 1, T)[:, None]
        path = np.repeat(tcp[None], T, 0)
        for a in range(2):
            path[:, a, 2] = tcp[a, 2] + s[:, 0] * (self.model.table_top_z - 0.04 - tcp[a, 2])
        path[:, :, 0] = tcp[None, :, 0]
        path[:, 0, 1] += 0.15  # beside the tray, over the table
        g = np.ones(T)
        return Proposal(RobotStateIn.create(q, gripper), ArmTrajectory.create(path[:, 0], g),
                        ArmTrajectory.create(path[:, 1], g), 0.05, scene=scene)


def test_ik_only_executes_the_collision_the_executor_refuses(dual_model):
    task = get_task("lift_tray")
    raw = ClosedLoop(task, dual_model, EvalConfig(mode="ik_only", max_decisions=2)).run_episode(_DownIntoTable(), 1000)
    assert raw.status is EpisodeStatus.COLLISION
    assert raw.decisions[0].raw_collision and raw.decisions[0].executed_collision
    safe = ClosedLoop(task, dual_model, EvalConfig(max_decisions=2)).run_episode(_DownIntoTable(), 1000)
    assert all(not d.executed_collision for d in safe.decisions)
    assert safe.decisions[0].raw_collision is not False  # the raw path collides (or is not even reachable)
    assert safe.decisions[0].outcome is not Outcome.UNCHANGED


def test_the_shipped_checkpoints_name_real_tasks_the_demo_task_among_them():
    """The shipped folders' data cards name registered tasks, and lift_tray (the demo's task) is one."""
    from rotri_exec.tasks.registry import task_names

    shipped = shipped_checkpoints()
    assert "lift_tray" in shipped and set(shipped) <= set(task_names())


@pytest.mark.parametrize("task", sorted(shipped_checkpoints()))
def test_shipped_checkpoint_two_episodes_counts_add_up(dual_model, task):
    from policy.evaluation.policies import RoTriDiffLoopPolicy

    ckpt = shipped_checkpoints()[task]
    lp = ClosedLoop(get_task(task), dual_model, EvalConfig(max_decisions=2))
    pol = RoTriDiffLoopPolicy.from_checkpoint(ckpt, steps=2)  # 2 denoising steps: accounting, not quality
    results = [lp.run_episode(pol, s) for s in (2000, 2001)]
    m = summarize(results)
    n = sum(len(r.decisions) for r in results)
    assert m["episodes"] == 2 and m["successes"] + sum(not r.success for r in results) == 2
    assert m["decisions"] == n and 2 <= n <= 4
    assert sum(m["outcome_counts"].values()) == n
    assert sum(v for v in m["outcome_shares"].values()) == pytest.approx(1.0)
    assert m["raw_checked"] <= n and m["executed_decisions"] <= n
    assert sum(m["status_counts"].values()) == 2
    assert m["executed_decisions"] == sum(d.executed_samples > 0 for r in results for d in r.decisions)
    assert m["executed_collisions"] == 0  # everything executed passed the executor's final check
    assert m["executed_drops"] == 0
    # an allowed touch before a grasp is within the checker's depth, and it is what the summary reports
    depth_mm = 1e3 * lp.executor.checker.cfg.grasp_approach_depth
    touches = [d.executed_touch_mm for r in results for d in r.decisions if d.executed_samples > 0]
    assert all(0.0 <= t <= depth_mm for t in touches)
    assert m["executed_touch_mm_max"] == max(touches, default=0.0)
    # a contact an executed path started in is within the checker's bound, and counted
    starts = [d.executed_start_contact_mm for r in results for d in r.decisions if d.executed_samples > 0]
    assert all(0.0 <= s <= 1e3 * lp.executor.checker.cfg.start_contact_depth for s in starts)
    assert m["executed_start_contacts"] == sum(s > 0 for s in starts)
    assert m["executed_start_contact_mm_max"] == max(starts, default=0.0)


class _ReceiverMisses(ExpertReplayPolicy):
    """handover_item's expert with the right gripper kept open: the receiving hand never closes,
    so the left's release lets the item fall from the handover height (about 30 cm)."""

    def propose(self, world, q, gripper, scene, k):
        p = super().propose(world, q, gripper, scene, k)
        p = dataclasses.replace(p, right=ArmTrajectory(p.right.pose, np.ones(p.T)))
        kp = p.keyposes
        return dataclasses.replace(p, keyposes=dataclasses.replace(
            kp, right=ArmTrajectory(kp.right.pose, np.ones(len(kp.index)))))


@pytest.mark.parametrize("mode", ["executor", "ik_only"])
def test_a_release_in_mid_air_is_refused_by_the_executor_and_dropped_by_ik_only(dual_model, mode):
    lp = ClosedLoop(get_task("handover_item"), dual_model, EvalConfig(mode=mode, max_decisions=9))
    res = lp.run_episode(_ReceiverMisses(), 1000)
    m = summarize([res])
    assert not res.success
    drops = [d for d in res.decisions if d.raw_drop]
    assert drops and m["raw_drop_rate"] == pytest.approx(len(drops) / m["raw_checked"])
    events = [e for d in res.decisions for e in d.events]
    if mode == "executor":
        assert all(d.outcome is Outcome.INFEASIBLE and "lets go of 'item'" in d.reason for d in drops)
        assert "grasp item left (pinch box)" in events and not any(e.startswith(("release", "drop")) for e in events)
        assert m["executed_drops"] == 0 == m["world_drops"]
    else:
        assert "drop item (onto table)" in events
        assert m["executed_drops"] >= 1 and all(d.executed_drop for d in drops)
        assert m["world_drops"] >= 1  # from the handover height, about 30 cm: more than release_drop


def test_ik_only_scene_lets_go_where_the_gripper_opens():
    """IK-only executes a proposal that opens a holding gripper (the executor rejects it); its raw and
    executed checks then see the object released, instead of the checker raising on the contradiction."""
    from policy.evaluation.loop import released
    from rotri_exec.types import Scene, SceneObject

    box = SceneObject("tray", {"type": "box", "size": [0.1, 0.3, 0.02]}, np.array([0.45, 0, 0.1, 0, 0, 0, 1.0]))
    scene = Scene((box,), {"left": "tray", "right": "tray"})
    out = released(scene, np.array([0.0, 0.99]), 0.5)
    assert out.held == {"left": "tray", "right": None} and out.objects == scene.objects
    assert released(scene, np.array([0.2, 0.4]), 0.5) is scene  # both closed: unchanged
    assert released(None, np.ones(2), 0.5) is None


def test_shipped_checkpoint_is_found_by_the_task_of_its_data_cards(tmp_path, monkeypatch):
    import json

    from policy.evaluation import checkpoints as ckpt_mod
    from rotri_exec.exceptions import NotFound

    if not (SHIPPED / "provenance.json").is_file():
        pytest.skip("no shipped checkpoint in policy/checkpoints/tiny")
    assert ckpt_mod.shipped_for("lift_tray") == SHIPPED  # the default scene's task
    # a folder per checkpoint: the task comes from its provenance's data cards, tiny wins a tie
    for name, task in (("tiny", "lift_tray"), ("a_other", "lift_tray"), ("ball", "lift_ball"), ("bare", "x")):
        d = tmp_path / name
        d.mkdir()
        cards = {"task": task} if name == "ball" else [{"task": task}]  # ship() writes a dict for one card
        (d / "provenance.json").write_text(json.dumps({"data_card": cards}))
        if name != "bare":  # no config.json: not a checkpoint
            (d / "config.json").write_text("{}")
    monkeypatch.setattr(ckpt_mod, "CHECKPOINTS", tmp_path)
    monkeypatch.setattr(ckpt_mod, "SHIPPED", tmp_path / "tiny")
    assert ckpt_mod.shipped_checkpoints() == {"lift_tray": tmp_path / "tiny", "lift_ball": tmp_path / "ball"}
    with pytest.raises(NotFound, match="lift_ball, lift_tray"):
        ckpt_mod.shipped_for("push_buttons")


def test_eval_cli_writes_results_that_name_their_policy(tmp_path, capsys):
    """``rotri-exec eval --out``: the results file records the policy's identity (variant, training
    seed, folder) so ``rotri-exec compare`` reads it without the checkpoint; the expert succeeds."""
    import json

    from policy.evaluation.checkpoints import checkpoint_identity, shipped_for
    from policy.evaluation.compare import load
    from rotri_exec.cli import main

    assert main(["eval", "--task", "lift_ball", "--checkpoint", "expert", "--episodes", "1", "--seed", "1000",
                 "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    path = tmp_path / "eval_lift_ball_executor.json"
    assert f"results: {path}" in out
    d = json.loads(path.read_text())
    assert d["format"] == "rotri-eval/1" and d["policy"] == {"variant": "expert", "train_seed": None,
                                                             "folder": "expert"}
    (ev,) = load([path])
    assert (ev.variant, ev.episodes, ev.successes, ev.eval_seeds) == ("expert", 1, 1, [1000])
    assert ev.decisions == d["metrics"]["decisions"] == len(d["episodes"][0]["decisions"])
    ship = shipped_for("lift_tray")
    meta = json.loads((ship / "meta.json").read_text())
    assert checkpoint_identity(str(ship)) == {"variant": "full", "train_seed": meta["train"]["seed"],
                                              "folder": str(ship.resolve())}
