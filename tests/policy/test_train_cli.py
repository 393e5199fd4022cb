"""``rotri-exec train``: the plug-in, exit codes, checkpoints and resuming."""

import json

from policy.inference import RoTriDiffPolicy
from policy.synthetic import write_synthetic
from rotri_exec.cli import main


def test_train_command_writes_checkpoints_and_resumes(tmp_path, capsys):
    data = tmp_path / "data"
    write_synthetic(data, n=2, T=12, n_points=1024)
    run = tmp_path / "run"
    args = ["train", "--data", str(data), "--config", "tiny", "--out", str(run), "--batch-size", "2",
            "--val-every", "2", "--no-progress"]
    assert main(args + ["--steps", "2"]) == 0
    first = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert first["status"] == "completed" and first["steps"] == 2
    for name in ("model.safetensors", "config.json", "normalizer.json", "meta.json"):
        assert (run / "best" / name).is_file()
    meta = json.loads((run / "best" / "meta.json").read_text())
    assert len(meta["train_episodes"]) == 1 and len(meta["val_episodes"]) == 1  # split by episode
    assert main(args + ["--steps", "4"]) == 0  # resumes from last/ at step 2
    second = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert second["steps"] == 4
    steps = [json.loads(x)["step"] for x in (run / "history.jsonl").read_text().splitlines()]
    assert steps == sorted(steps) and steps[0] == 2 and steps[-1] == 4
    assert main(args + ["--steps", "4"]) == 0  # nothing left to do
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["status"] == "already_done"
    pol = RoTriDiffPolicy.from_checkpoint(run / "last")
    assert pol.cfg.rate_hz == 20.0 and pol.cfg.name == "tiny"


def test_train_command_rejects_bad_input(tmp_path, capsys):
    assert main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "run")]) == 2
    assert "no *.h5" in capsys.readouterr().err


def test_train_command_overrides_config_fields(tmp_path, capsys):
    data = tmp_path / "data"
    write_synthetic(data, n=2, T=12, n_points=1024)
    run = tmp_path / "run"
    args = ["train", "--data", str(data), "--config", "tiny", "--out", str(run), "--batch-size", "2",
            "--val-every", "2", "--steps", "2", "--no-progress"]
    assert main(args + ["--set", "w_time=1", "--set", "num_inference_steps=8"]) == 0
    cfg = RoTriDiffPolicy.from_checkpoint(run / "best").cfg
    assert cfg.w_time == 1.0 and isinstance(cfg.w_time, float) and cfg.num_inference_steps == 8
    assert cfg.w_c == 0.05  # the others keep the config's values
    capsys.readouterr()
    for bad, says in ((["--set", "w_tim=1"], "no such config field"), (["--set", "w_time"], "FIELD=VALUE"),
                      (["--set", "num_inference_steps=many"], "must be a int"),
                      (["--set", "w_time=-1"], "w_time")):
        assert main(args + ["--out", str(tmp_path / "bad")] + bad) == 2
        assert says in capsys.readouterr().err


def test_set_values_are_checked_and_a_resume_keeps_its_config(tmp_path, capsys):
    data = tmp_path / "data"
    write_synthetic(data, n=2, T=12, n_points=1024)
    base = ["train", "--data", str(data), "--config", "tiny", "--batch-size", "2", "--val-every", "2", "--steps", "2",
            "--no-progress"]
    for bad, says in ((["--set", "w_time=null"], "cannot be null"), (["--set", "w_time=Infinity"], "finite"),
                      (["--set", "sa_channels=[32.5]"], "must be like"), (["--set", "rope_freq_range=[1, \"a\"]"], "like")):
        assert main(base + ["--out", str(tmp_path / "bad")] + bad) == 2, bad
        assert says in capsys.readouterr().err
    run = tmp_path / "run"
    assert main(base + ["--out", str(run), "--set", "rope_freq_range=[2, 50]"]) == 0  # ints for a float pair
    assert RoTriDiffPolicy.from_checkpoint(run / "last").cfg.rope_freq_range == (2.0, 50.0)
    capsys.readouterr()
    # resuming the run with another config would silently keep the old one: refused
    assert main(base[:-3] + ["--steps", "4", "--no-progress", "--out", str(run), "--set", "w_time=1.0",
                             "--set", "rope_freq_range=[2, 50]"]) == 2
    assert "w_time" in capsys.readouterr().err
    assert main(base[:-3] + ["--steps", "4", "--no-progress", "--out", str(run), "--set", "rope_freq_range=[2, 50]"]) == 0


def test_init_from_starts_a_new_run_from_a_checkpoint_with_other_loss_weights(tmp_path, capsys):
    """--init-from: the new run's first weights are the checkpoint's (its losses at step 0 equal
    the source's, the normaliser is the source's), only loss weights may differ, and it is recorded."""
    import torch

    from policy.checkpoint import load_checkpoint
    from policy.data import collate
    from policy.train import build

    data = tmp_path / "data"
    write_synthetic(data, n=2, T=12, n_points=1024)
    base = ["train", "--data", str(data), "--config", "tiny", "--batch-size", "2", "--val-every", "2",
            "--no-progress"]
    src = tmp_path / "src"
    assert main(base + ["--out", str(src), "--steps", "4"]) == 0
    capsys.readouterr()
    ft = tmp_path / "ft"
    assert main(base + ["--out", str(ft), "--steps", "2", "--init-from", str(src), "--set", "w_k=1.0",
                        "--set", "w_c=1.0"]) == 0
    first = json.loads((ft / "history.jsonl").read_text().splitlines()[0])
    assert first["step"] == 2
    a, b = load_checkpoint(src / "best"), load_checkpoint(ft / "best")
    assert b.cfg.w_k == 1.0 and a.cfg.w_k == 0.05
    assert torch.equal(a.normalizer.pos_min, b.normalizer.pos_min)
    assert json.loads((ft / "best" / "meta.json").read_text())["train"]["init_from"] == str(src)
    # the same batch through the source and through a fresh net initialised from it: identical outputs
    from policy.configs import TRAIN_BASES, get_config
    from policy.train import init_weights

    cfg = get_config("tiny").replace(w_k=1.0)
    net, train_ds, *_ = build(data, cfg, TRAIN_BASES["tiny"])
    init_weights(net, src)
    batch = collate([train_ds[0]])
    gen = lambda: torch.Generator().manual_seed(3)
    with torch.no_grad():
        la, lb = a.eval()(batch, generator=gen()), net.eval()(batch, generator=gen())
    assert torch.allclose(la["L_k"], lb["L_k"]) and torch.allclose(la["L_rotri"], lb["L_rotri"])
    assert not torch.allclose(la["loss"], lb["loss"])  # weighed differently
    # another network is refused, naming the field
    assert main(base + ["--out", str(tmp_path / "bad"), "--steps", "2", "--init-from", str(src),
                        "--set", "d_model=48", "--set", "n_heads=3"]) == 2
    assert "d_model" in capsys.readouterr().err
