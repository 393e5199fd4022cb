"""Workers build the model and checker before their first episode: the run's start-up is
measured apart from the audit itself, and no episode builds the default scene's tools."""

import pytest
from test_audit_dataset import checker_factory_or_skip

from rotri_exec.audit import AuditConfig, AuditRunner
from rotri_exec.audit.episode import EpisodeAuditor


@pytest.fixture(scope="module")
def data(tmp_path_factory, dual_model):
    from rotri_exec.audit.synthetic import Generator

    checker_factory_or_skip()
    root = tmp_path_factory.mktemp("startup") / "data"
    Generator(dual_model, T=40).write(root, n_clean=1)
    return root


class CountingAuditor(EpisodeAuditor):
    """Records whether the default scene's tools existed when each episode began."""

    seen: list = []

    def audit(self, ref):
        CountingAuditor.seen.append("" in self._tools)
        return super().audit(ref)


def test_inline_worker_is_ready_before_the_first_episode(data, tmp_path, monkeypatch):
    import rotri_exec.audit.runner as runner

    CountingAuditor.seen = []
    monkeypatch.setattr(runner, "EpisodeAuditor", CountingAuditor)
    stats = AuditRunner(AuditConfig(), workers=1, progress=False).run([data], tmp_path)
    assert stats.audited == len(CountingAuditor.seen) > 0
    assert all(CountingAuditor.seen)  # the default scene's model and checker came first
    assert 0.0 < stats.startup_s < stats.wall_s
    assert stats.steady_episodes_per_s >= stats.episodes_per_s


@pytest.mark.slow
def test_ray_actors_are_ready_before_the_first_chunk(data, tmp_path):
    pytest.importorskip("ray")
    stats = AuditRunner(AuditConfig(), workers=2, chunk=2, ray_address="local", progress=False).run(
        [data], tmp_path)
    assert stats.backend == "ray" and stats.audited > 0
    assert 0.0 < stats.startup_s < stats.wall_s
    assert stats.steady_episodes_per_s >= stats.episodes_per_s
