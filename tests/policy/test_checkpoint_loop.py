"""A checkpoint's loop settings (``loop.json``): how its proposals are decoded in the closed loop,
chosen on validation seeds, applied by ``rotri-exec eval`` and the demo unless the user sets
the field or passes ``--no-checkpoint-loop``."""

import json
import shutil

import pytest

from policy.evaluation.checkpoints import EXPERT, LOOP_FILE, shipped_for
from policy.evaluation.loop import EvalConfig
from policy.evaluation.run import checkpoint_loop, with_checkpoint_loop
from rotri_exec.exceptions import ConfigError


def _folder(tmp_path, loop=None):
    d = tmp_path / "ckpt"
    d.mkdir()
    (d / "config.json").write_text("{}")
    if loop is not None:
        (d / LOOP_FILE).write_text(json.dumps(loop))
    return d


def test_the_checkpoint_settings_fill_the_fields_left_at_their_defaults(tmp_path):
    d = _folder(tmp_path, {"config": {"gripper_from_keyposes": True, "gripper_debounce": 2},
                           "chosen_on": "validation seeds 500-519"})
    assert checkpoint_loop(d) == {"gripper_from_keyposes": True, "gripper_debounce": 2}
    cfg, applied = with_checkpoint_loop(None, d)
    assert cfg.gripper_from_keyposes and cfg.gripper_debounce == 2 and applied == checkpoint_loop(d)
    # a field the user set keeps the user's value
    cfg, applied = with_checkpoint_loop(EvalConfig(gripper_debounce=3, max_decisions=4), d)
    assert cfg.gripper_debounce == 3 and cfg.gripper_from_keyposes and cfg.max_decisions == 4
    assert applied == {"gripper_from_keyposes": True}
    # the fields the user named keep the user's value even where it is the default (the CLI's case)
    cfg, applied = with_checkpoint_loop(EvalConfig(gripper_from_keyposes=False), d, explicit={"gripper_from_keyposes"})
    assert not cfg.gripper_from_keyposes and cfg.gripper_debounce == 2 and applied == {"gripper_debounce": 2}


def test_no_settings_and_the_expert_change_nothing(tmp_path):
    d = _folder(tmp_path)
    assert checkpoint_loop(d) == {} and checkpoint_loop(EXPERT) == {} and checkpoint_loop(None) == {}
    cfg, applied = with_checkpoint_loop(EvalConfig(), d)
    assert cfg == EvalConfig() and applied == {}


@pytest.mark.parametrize("loop", [{"config": {"gripper_from_keypose": True}}, {"config": {"mode": "ik_only"}},
                                  {"config": {"plan_budget_s": 1.0}}, {"config": {"gripper_from_keyposes": "false"}},
                                  {"config": {"gripper_debounce": True}}, {"config": {"gripper_debounce": -1}},
                                  {"config": [1]}, ["x"]])
def test_bad_settings_are_refused_with_the_file_named(tmp_path, loop):
    d = _folder(tmp_path, loop)
    with pytest.raises(ConfigError, match=LOOP_FILE):
        checkpoint_loop(d)


def test_eval_applies_them_and_records_them(tmp_path, capsys):
    from rotri_exec.cli import main

    src = shipped_for("lift_ball")
    d = tmp_path / "ball"
    shutil.copytree(src, d)
    (d / LOOP_FILE).write_text(json.dumps({"config": {"gripper_from_keyposes": True}}))
    for flags, expect in (([], True), (["--no-checkpoint-loop"], False), (["--no-gripper-from-keyposes"], False)):
        out = tmp_path / ("out" + "".join(flags))
        assert main(["eval", "--task", "lift_ball", "--checkpoint", str(d), "--episodes", "1", "--seed", "1000",
                     "--max-decisions", "1", "--out", str(out), *flags]) == 0
        res = json.loads((out / "eval_lift_ball_executor.json").read_text())
        assert res["config"]["gripper_from_keyposes"] is expect
        assert res["checkpoint_loop"] == ({"gripper_from_keyposes": True} if expect else {})
        assert ("loop settings of the checkpoint" in capsys.readouterr().err) is expect
        assert res["config"]["gripper_debounce"] == 0  # EvalConfig's default where nobody sets it
