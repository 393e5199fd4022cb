"""Scripted demonstrations in MuJoCo (run_expert(world="mujoco"), rotri-exec demos --world mujoco):
every controller sample streamed into physics, the recorded bodies are the physics state."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")

from rotri_exec.cli import main
from rotri_exec.tasks.expert import PHYSICS_GRIPPER_S, run_expert
from rotri_exec.tasks.registry import get_task


@pytest.mark.parametrize("name", ["lift_tray", "put_item_in_drawer"])
def test_the_expert_succeeds_in_physics(dual_model, name):
    task = get_task(name)
    inst = task.sample(0)
    roll = run_expert(task, inst, dual_model, world="mujoco")
    assert roll.success, roll.reason
    assert not any(e.kind in ("collision", "hold_broken", "drop") for e in roll.events), roll.events
    if name == "lift_tray":  # the tray's recorded poses are physics': it rises with both holds
        z = roll.body_poses["tray"][:, 2]
        assert z[-1] - z[0] > 0.15
        both = [k for k in range(roll.T) if roll.held["left"][k] == roll.held["right"][k] == "tray"]
        assert both and z[both[-1]] > z[0] + 0.15
    else:  # the item was let go into the drawer and moved with it afterwards (it rides on the floor)
        item, drawer = roll.body_poses["item"], roll.body_poses["drawer"]
        assert np.linalg.norm(item[-1, :2] - drawer[-1, :2]) < 0.09


def test_physics_waits_for_the_gripper(dual_model):
    task = get_task("lift_tray")
    roll = run_expert(task, task.sample(1), dual_model, world="mujoco")
    kin = run_expert(task, task.sample(1), dual_model)
    closed = np.flatnonzero(np.diff(roll.gripper[:, 0]) < 0)[0] + 1  # the frame the left command closes
    moving = np.flatnonzero(np.abs(roll.qd[closed:]).max(axis=1) > 1e-6)[0]  # frames at rest after it
    assert moving / roll.record_hz >= PHYSICS_GRIPPER_S - 1e-9
    assert roll.T > kin.T  # the kinematic grippers act at once


def test_demos_command_records_the_world(tmp_path, capsys):
    out = tmp_path / "d"
    assert main(["demos", "--task", "push_buttons", "--episodes", "1", "--world", "mujoco", "--out", str(out),
                 "--no-progress"]) == 0
    card = json.loads((out / "dataset.json").read_text())
    assert card["generation"]["world"]["name"] == "mujoco" and card["generation"]["world"]["mujoco"]
