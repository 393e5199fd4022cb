"""Runner: same results with 1 worker, 2 worker processes and a local Ray; resume; streaming."""

from pathlib import Path

import pytest
from test_audit_dataset import checker_factory_or_skip

from rotri_exec.audit import AuditConfig, AuditRunner
from rotri_exec.audit.state import ResultStore, iter_results
from rotri_exec.exceptions import ConfigError


@pytest.fixture(scope="module")
def factory():
    return checker_factory_or_skip()


@pytest.fixture(scope="module")
def data(tmp_path_factory, dual_model, factory):
    from rotri_exec.audit.synthetic import Generator

    root = tmp_path_factory.mktemp("runner") / "data"
    Generator(dual_model, T=40).write(root, n_clean=3)  # 12 episodes
    return root


def canonical(out: Path) -> dict:
    """Results by id without the timings (which differ between runs)."""
    res = {}
    for d in iter_results(out):
        d.pop("timings_ms")
        assert d["id"] not in res, f"{d['id']} twice"
        res[d["id"]] = d
    return res


@pytest.fixture(scope="module")
def reference(data, factory, tmp_path_factory):
    out = tmp_path_factory.mktemp("ref")
    AuditRunner(AuditConfig(), workers=1, progress=False, checker_factory=factory).run([data], out)
    return canonical(out)


def test_two_workers_same_result(data, factory, reference, tmp_path):
    stats = AuditRunner(AuditConfig(), workers=2, chunk=2, progress=False, checker_factory=factory).run(
        [data], tmp_path)
    assert stats.backend == "local" and stats.audited == 12
    assert canonical(tmp_path) == reference


def test_local_ray_same_result(data, factory, reference, tmp_path):
    pytest.importorskip("ray")
    stats = AuditRunner(AuditConfig(), workers=2, chunk=2, ray_address="local", progress=False,
                        checker_factory=factory).run([data], tmp_path)
    assert stats.backend == "ray" and stats.audited == 12
    assert canonical(tmp_path) == reference


def test_interrupted_run_resumes(data, factory, reference, tmp_path):
    runner = AuditRunner(AuditConfig(), workers=1, progress=False, checker_factory=factory, limit=5)
    first = runner.run([data], tmp_path)
    assert first.audited == 5 and len(canonical(tmp_path)) == 5
    # a kill in the middle of a write leaves a torn line: it is cut off and that episode redone
    with open(tmp_path / "results.jsonl", "a") as f:
        f.write('{"id": "data/clean_0')
    second = AuditRunner(AuditConfig(), workers=2, progress=False, checker_factory=factory).run([data], tmp_path)
    assert second.resumed == 5 and second.audited == 7
    assert canonical(tmp_path) == reference
    third = AuditRunner(AuditConfig(), workers=1, progress=False, checker_factory=factory).run([data], tmp_path)
    assert third.audited == 0 and third.resumed == 12


def test_resume_with_another_config_is_refused(data, factory, tmp_path):
    AuditRunner(AuditConfig(), progress=False, checker_factory=factory, limit=1).run([data], tmp_path)
    with pytest.raises(ConfigError, match="another configuration"):
        AuditRunner(AuditConfig(accel_planned=5.0), progress=False, checker_factory=factory).run([data], tmp_path)
    stats = AuditRunner(AuditConfig(accel_planned=5.0), progress=False, checker_factory=factory,
                        limit=2).run([data], tmp_path, restart=True)
    assert stats.resumed == 0 and len(canonical(tmp_path)) == 2


def test_results_are_streamed_to_disk(data, factory, tmp_path):
    """Each result is on disk before the next episode is audited (nothing accumulates in memory)."""
    seen = []

    class Spy(ResultStore):
        def append(self, audit):
            seen.append(len((tmp_path / "results.jsonl").read_text().splitlines()))
            super().append(audit)

    import rotri_exec.audit.runner as R
    orig = R.ResultStore
    R.ResultStore = Spy
    try:
        AuditRunner(AuditConfig(), workers=1, progress=False, checker_factory=factory).run([data], tmp_path)
    finally:
        R.ResultStore = orig
    assert seen == list(range(12))


def test_bad_options():
    with pytest.raises(ConfigError):
        AuditRunner(workers=0)
    with pytest.raises(ConfigError):
        AuditConfig(accel_planned=30.0, accel_limit=20.0)
