"""The comparison table: variants read back from configs, split evaluations merged once, mean and std
over training seeds."""

import json

import numpy as np
import pytest

from policy.configs import ABLATIONS, get_config
from policy.evaluation.checkpoints import variant_of
from policy.evaluation.compare import cells, load, markdown
from rotri_exec.exceptions import InvalidInput


@pytest.mark.parametrize("name", ABLATIONS)
def test_variant_of_inverts_ablation(name):
    for base in ("tiny", "paper"):
        cfg = json.loads(json.dumps(get_config(base, name).to_dict()))  # as written to config.json
        assert variant_of(cfg) == name


def _checkpoint(root, name, ablation, seed):
    d = root / name / "best"
    d.mkdir(parents=True)
    (d / "config.json").write_text(json.dumps(get_config("tiny", ablation).to_dict()))
    (d / "meta.json").write_text(json.dumps({"train": {"seed": seed}}))
    return root / name


def _results(path, ckpt, seeds, success, raw_col, mode="executor", task="lift_tray"):
    """A rotri-eval/1 file: one episode per seed, ``success[i]`` for seed i, 3 decisions each,
    ``raw_col`` of the checked decisions colliding."""
    n = len(seeds)
    checked = 3 * n
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({
        "format": "rotri-eval/1", "task": task, "checkpoint": str(ckpt), "seeds": [seeds[0], seeds[-1]],
        "config": {"mode": mode},
        "metrics": {"episodes": n, "successes": int(sum(success)), "decisions": 3 * n, "executed_collisions": 0,
                    "raw_checked": checked, "raw_collision_rate": raw_col / checked},
        "episodes": [{"seed": s, "status": "success" if ok else "budget"} for s, ok in zip(seeds, success)]}))
    return path


def test_split_evaluation_merges_to_the_whole(tmp_path):
    ck = _checkpoint(tmp_path, "full0", "full", 0)
    a = _results(tmp_path / "a.json", ck, [1000, 1001, 1002], [1, 0, 1], raw_col=2)
    b = _results(tmp_path / "b.json", ck, [1003, 1004], [1, 1], raw_col=1)
    (ev,) = load([a, b])
    assert (ev.variant, ev.train_seed, ev.episodes, ev.successes) == ("full", 0, 5, 4)
    assert ev.success_rate == pytest.approx(0.8)
    assert ev.raw_collision_rate == pytest.approx(3 / 15)
    assert sorted(ev.eval_seeds) == [1000, 1001, 1002, 1003, 1004]
    with pytest.raises(InvalidInput, match="already counted"):
        load([a, b, a])


def test_one_checkpoint_however_its_path_is_spelled(tmp_path, monkeypatch):
    ck = _checkpoint(tmp_path, "full0", "full", 0)
    monkeypatch.chdir(tmp_path)
    a = _results(tmp_path / "a.json", "full0", [1000, 1001], [1, 0], raw_col=0)  # relative
    b = _results(tmp_path / "b.json", ck.resolve(), [1002], [1], raw_col=0)  # absolute (the shipped default)
    (ev,) = load([a, b])
    assert (ev.episodes, ev.successes, sorted(ev.eval_seeds)) == (3, 2, [1000, 1001, 1002])


def test_cell_is_mean_and_std_over_training_seeds(tmp_path):
    seeds = list(range(1000, 1010))
    rng = np.random.default_rng(3)
    files, rates = [], {"full": [], "rotri_off": []}
    for variant, r in rates.items():
        for s in range(3):
            ok = rng.random(10) < 0.6
            r.append(ok.mean())
            files.append(_results(tmp_path / f"{variant}{s}.json", _checkpoint(tmp_path, f"{variant}{s}", variant, s),
                                  seeds, ok.astype(int), raw_col=0))
    cs = cells(load(files))
    for variant, r in rates.items():
        c = cs[(variant, "executor", "lift_tray")]
        assert c.mean == pytest.approx(np.mean(r)) and c.std == pytest.approx(np.std(r))
        assert sorted(c.rates) == pytest.approx(sorted(r))
    table = markdown(load(files))
    assert table.splitlines()[2].startswith("| full | executor | ")  # the full method first
    assert f"{100 * np.mean(rates['rotri_off']):.0f} ± {100 * np.std(rates['rotri_off']):.0f} (n=3)" in table


def test_cells_refuse_mixed_tests_and_repeated_seeds(tmp_path):
    a = _results(tmp_path / "a.json", _checkpoint(tmp_path, "s0", "full", 0), [1000, 1001], [1, 1], 0)
    b = _results(tmp_path / "b.json", _checkpoint(tmp_path, "s1", "full", 1), [500, 501], [1, 0], 0)
    with pytest.raises(InvalidInput, match="different episode seeds"):
        cells(load([a, b]))
    c = _results(tmp_path / "c.json", _checkpoint(tmp_path, "s0b", "full", 0), [1000, 1001], [0, 0], 0)
    with pytest.raises(InvalidInput, match="same training seed"):
        cells(load([a, c]))


def test_cli_merges_a_glob_and_reports_missing_files(tmp_path, capsys):
    from rotri_exec.cli import EXIT_BAD_INPUT, main

    ck = _checkpoint(tmp_path, "off0", "rotri_off", 0)
    _results(tmp_path / "r" / "a.json", ck, [1000, 1001], [1, 0], 0)
    _results(tmp_path / "r" / "b.json", ck, [1002, 1003], [1, 1], 0)
    assert main(["compare", str(tmp_path / "r" / "*.json")]) == 0
    assert "| rotri_off | executor | 75 ± 0 (n=1) | 75 | 0 |" in capsys.readouterr().out
    assert main(["compare", str(tmp_path / "none" / "*.json")]) == EXIT_BAD_INPUT
    assert "no such file" in capsys.readouterr().err


def test_table_from_recorded_identity_after_the_checkpoint_is_gone(tmp_path):
    import shutil

    from policy.evaluation.checkpoints import checkpoint_identity

    ck = _checkpoint(tmp_path, "sp5", "sparse5", 2)
    ident = checkpoint_identity(str(ck))
    assert ident == {"variant": "sparse5", "train_seed": 2, "folder": str((ck / "best").resolve())}
    a = _results(tmp_path / "a.json", ck, [1000, 1001], [1, 0], 0)
    legacy = _results(tmp_path / "legacy.json", ck, [1002], [1], 0)
    d = json.loads(a.read_text())
    a.write_text(json.dumps({**d, "policy": ident}))  # as rotri-exec eval writes it
    shutil.rmtree(ck)
    (ev,) = load([a])
    assert (ev.variant, ev.train_seed, ev.episodes) == ("sparse5", 2, 2)
    with pytest.raises(InvalidInput, match="records no policy identity"):
        load([legacy])
