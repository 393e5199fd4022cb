"""Shipping a run's best checkpoint into the package: files copied byte for byte, provenance
with every demonstration set's data card, the size limit enforced."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from policy.evaluation import ship as ship_mod
from rotri_exec.exceptions import InvalidInput

SHIPPED = Path(ship_mod.__file__).resolve().parents[1] / "checkpoints" / "tiny"


def _run(tmp_path: Path) -> Path:
    run = tmp_path / "run"
    shutil.copytree(SHIPPED, run / "best")
    (run / "best" / "provenance.json").unlink()
    return run


def _data(tmp_path: Path, name: str, count: int, seed: int) -> Path:
    d = tmp_path / name
    d.mkdir()
    card = {"count": count, "seed": seed, "task": "lift_tray", "episodes": [{"seed": seed + i} for i in range(count)]}
    (d / "dataset.json").write_text(json.dumps(card))
    return d


def test_ship_copies_the_checkpoint_and_records_every_data_card(tmp_path):
    run = _run(tmp_path)
    a, b = _data(tmp_path, "a", 3, 0), _data(tmp_path, "b", 5, 2000)
    dest = tmp_path / "dest"
    rc = ship_mod.main([str(run), str(a), str(b), str(dest), "--data-cmd", "demos a", "--data-cmd", "demos b",
                        "--convert-cmd", "convert a", "--convert-cmd", "convert b", "--train-cmd", "train"])
    assert rc == 0
    for f in ship_mod.FILES:
        assert (dest / f).read_bytes() == (run / "best" / f).read_bytes()
    rec = json.loads((dest / "provenance.json").read_text())
    assert rec["commands"] == {"data": ["demos a", "demos b"], "convert": ["convert a", "convert b"], "train": "train"}
    assert [c["count"] for c in rec["data_card"]] == [3, 5]
    assert all("episodes" not in c for c in rec["data_card"])
    meta = json.loads((run / "best" / "meta.json").read_text())
    assert rec["step"] == meta["step"] and rec["train_episodes"] == meta["train_episodes"]
    assert rec["bytes"] == sum((dest / f).stat().st_size for f in ship_mod.FILES)


def test_ship_with_one_data_dir_keeps_the_single_card(tmp_path):
    run = _run(tmp_path)
    a = _data(tmp_path, "a", 4, 0)
    rec = ship_mod.ship(run, a, tmp_path / "dest", {"data": "d", "convert": "c", "train": "t"})
    assert rec["data_card"]["count"] == 4


def test_ship_refuses_a_checkpoint_over_the_limit_and_a_mismatched_command_list(tmp_path, monkeypatch):
    run = _run(tmp_path)
    a = _data(tmp_path, "a", 1, 0)
    monkeypatch.setattr(ship_mod, "LIMIT_BYTES", 1000)
    with pytest.raises(InvalidInput, match="MB"):
        ship_mod.ship(run, a, tmp_path / "dest", {})
    assert not (tmp_path / "dest").exists()
    with pytest.raises(SystemExit):
        ship_mod.main([str(run), str(a), str(tmp_path / "d2"), "--data-cmd", "x", "--data-cmd", "y",
                       "--convert-cmd", "c", "--train-cmd", "t"])


def test_ship_writes_the_loop_settings_eval_reads(tmp_path):
    from policy.evaluation.run import LOOP_FILE, checkpoint_loop
    from rotri_exec.exceptions import ConfigError

    run, a = _run(tmp_path), _data(tmp_path, "a", 2, 0)
    dest = tmp_path / "dest"
    base = [str(run), str(a), str(dest), "--data-cmd", "d", "--convert-cmd", "c", "--train-cmd", "t"]
    assert ship_mod.main(base + ["--loop", "gripper_from_keyposes=true", "--loop", "gripper_debounce=2",
                                 "--loop-chosen-on", "val 500-539"]) == 0
    assert checkpoint_loop(dest) == {"gripper_from_keyposes": True, "gripper_debounce": 2}
    assert json.loads((dest / LOOP_FILE).read_text())["chosen_on"] == "val 500-539"
    for bad in ({"gripper_from_keypose": True}, {"gripper_debounce": -1}):  # checked before anything is written
        with pytest.raises(ConfigError, match=LOOP_FILE):
            ship_mod.write_loop(dest, bad)
    assert checkpoint_loop(dest) == {"gripper_from_keyposes": True, "gripper_debounce": 2}
    assert json.loads((dest / "provenance.json").read_text())["loop"] == checkpoint_loop(dest)
    for bad in ("gripper_debounce", "gripper_debounce=two"):
        with pytest.raises(SystemExit):
            ship_mod.main(base + ["--loop", bad])
    # an invalid setting refuses before anything is copied; re-shipping without settings drops the old ones
    with pytest.raises(ConfigError):
        ship_mod.main([str(run), str(a), str(tmp_path / "d3"), "--data-cmd", "d", "--convert-cmd", "c",
                       "--train-cmd", "t", "--loop", "plan_budget_s=1.0"])
    assert not (tmp_path / "d3").exists()
    assert ship_mod.main(base) == 0 and not (dest / LOOP_FILE).exists()


def test_set_loop_gives_a_shipped_checkpoint_new_settings_and_records_them(tmp_path):
    from policy.evaluation.run import checkpoint_loop

    run, a = _run(tmp_path), _data(tmp_path, "a", 2, 0)
    dest = tmp_path / "dest"
    assert ship_mod.main([str(run), str(a), str(dest), "--data-cmd", "d", "--convert-cmd", "c", "--train-cmd", "t"]) == 0
    assert checkpoint_loop(dest) == {}
    assert ship_mod.main_set_loop(["--set-loop", str(dest), "--loop", "snap_to_keypose=true",
                                   "--loop-chosen-on", "val 500-509"]) == 0
    assert checkpoint_loop(dest) == {"snap_to_keypose": True}
    rec = json.loads((dest / "provenance.json").read_text())
    assert rec["loop"] == {"snap_to_keypose": True} and rec["loop_chosen_on"] == "val 500-509"
    with pytest.raises(SystemExit):
        ship_mod.main_set_loop(["--set-loop", str(dest), "--loop", "snap_to_keypose", "--loop-chosen-on", "x"])
