"""`rotri-exec audit`: exit codes, report files, stdout summary, bad input."""

import json

from test_audit_dataset import checker_factory_or_skip

from rotri_exec.cli import main


def test_cli_audit_writes_report_and_fails_on_faults(tmp_path, dual_model, capsys):
    checker_factory_or_skip()
    from rotri_exec.audit.synthetic import Generator

    data = tmp_path / "data"
    gen = Generator(dual_model, T=30)
    from rotri_exec.episodes import write_episode
    data.mkdir()
    write_episode(data / "ok.h5", gen.clean(0))
    write_episode(data / "hit.h5", gen.collision())
    out = tmp_path / "rep"
    rc = main(["audit", str(data), "--out", str(out), "--workers", "1", "--no-progress", "--no-meshcat"])
    text = capsys.readouterr().out
    assert rc == 1
    assert "audit: 2 episodes" in text and "collision@15" in text and "unreadable episodes: 0" in text
    rep = json.loads((out / "report.json").read_text())
    assert {e["id"]: e["status"] for e in rep["episodes"]} == {"data/ok.h5": "passed", "data/hit.h5": "failed"}
    assert (out / "report.html").exists()
    # only the clean episode: exit 0
    rc = main(["audit", str(data / "ok.h5"), "--out", str(tmp_path / "rep2"), "--workers", "1", "--no-progress",
               "--no-meshcat"])
    assert rc == 0


def test_cli_bad_input(tmp_path, capsys):
    assert main(["audit", str(tmp_path / "missing"), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert "does not exist" in capsys.readouterr().err
    (tmp_path / "notes.txt").write_text("x")
    assert main(["audit", str(tmp_path / "notes.txt"), "--out", str(tmp_path / "r"), "--no-progress"]) == 2
    assert main(["audit", str(tmp_path), "--out", str(tmp_path / "r"), "--workers", "0", "--no-progress"]) == 2
