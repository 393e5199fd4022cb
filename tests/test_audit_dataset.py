"""Audit of a generated dataset with planted faults: exactly those found, at their steps.

Uses the real checker (rotri_exec.checks.FeasibilityChecker) and real Pinocchio/Coal
geometry. The dataset (rotri_exec.audit.synthetic) is built from smooth joint paths of
the dual model; its clean paths are verified collision-free by the checker itself.
"""

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from rotri_exec.audit import AuditConfig, AuditRunner, AuditStatus, Severity
from rotri_exec.audit.metrics import acceleration_finding, closure_drift
from rotri_exec.audit.report import build_report
from rotri_exec.audit.state import iter_results

T = 60


def checker_factory_or_skip():
    """None = the auditor's default factory: the real rotri_exec.checks.FeasibilityChecker."""
    pytest.importorskip("rotri_exec.checks", reason="the audit needs the checker (rotri_exec.checks)")


@pytest.fixture(scope="module")
def factory():
    return checker_factory_or_skip()


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, dual_model, factory):
    from rotri_exec.audit.episode import default_checker_factory
    from rotri_exec.audit.synthetic import Generator

    checker = (factory or default_checker_factory)(dual_model, None)
    root = tmp_path_factory.mktemp("audit") / "data"
    manifest = Generator(dual_model, T=T, checker=checker).write(root, n_clean=3)
    return root, manifest


@pytest.fixture(scope="module")
def audited(dataset, factory, tmp_path_factory):
    root, manifest = dataset
    out = tmp_path_factory.mktemp("report")
    stats = AuditRunner(AuditConfig(), workers=1, progress=False, checker_factory=factory).run([root], out)
    from rotri_exec.audit.episode import EpisodeAuditor
    summary, text = build_report(out, worst_k=2, auditor=EpisodeAuditor(checker_factory=factory), stats=stats)
    results = {Path(d["id"]).name: d for d in iter_results(out)}
    return out, results, summary, text, manifest


def test_every_episode_audited_once(audited, dataset):
    out, results, summary, _, manifest = audited
    n_files = len(list(dataset[0].glob("*.h5")))
    assert summary.total == n_files == len(results) == 3 + 2 + 7
    lines = (out / "results.jsonl").read_text().splitlines()
    assert len(lines) == n_files  # nothing skipped, nothing twice


def test_planted_faults_found_at_their_steps(audited):
    _, results, _, _, manifest = audited
    expected: dict[str, dict] = {}
    for p in manifest["planted"]:
        expected.setdefault(p["id"], {})[p["check"]] = set(p["steps"])
    for eid, checks in expected.items():
        d = results[eid]
        failed = {f["check"]: f for f in d["findings"] if not f["passed"]}
        assert set(failed) == set(checks), f"{eid}: failed {sorted(failed)}, planted {sorted(checks)}"
        for check, steps in checks.items():
            if steps:
                assert failed[check]["step"] in steps, f"{eid}: {check} at {failed[check]['step']}, planted {steps}"


def test_severity_and_status_of_faults(audited):
    _, results, _, _, _ = audited
    assert results["fault_collision.h5"]["severity"] == "critical"
    for eid in ("fault_closure_drift.h5", "fault_joint_limits.h5", "fault_joint_velocity.h5"):
        assert results[eid]["status"] == "failed" and results[eid]["severity"] == "error"
    for eid in ("fault_corrupt.h5", "fault_nan.h5", "fault_missing_field.h5"):
        assert results[eid]["status"] == "unreadable"
    nan = results["fault_nan.h5"]["findings"][0]
    assert nan["where"]["field"] == "q" and nan["step"] == T // 2
    missing = results["fault_missing_field.h5"]["findings"][0]
    assert missing["where"]["field"] == "gripper"


def test_no_false_alarms_on_clean_episodes(audited):
    _, results, _, _, manifest = audited
    for eid in manifest["clean"]:
        d = results[eid]
        assert d["status"] == "passed", (eid, [f for f in d["findings"] if not f["passed"]])
        assert d["severity"] == "pass", (eid, [f for f in d["findings"] if f["severity"] != "pass"])
    # the TCP-only copy went through IK and reproduces the joint-space episode's metrics
    a, b = results["clean_000.h5"]["metrics"], results["clean_tcp_only.h5"]["metrics"]
    assert b["ik_max_pos_err_mm"] < 0.1
    assert a["min_inter_arm_distance"] == pytest.approx(b["min_inter_arm_distance"], abs=1e-3)


def test_closure_drift_metric_matches_the_planted_drift(audited):
    from rotri_exec.audit.synthetic import DRIFT_MM
    _, results, _, _, _ = audited
    assert results["fault_closure_drift.h5"]["metrics"]["max_closure_drift_mm"] == pytest.approx(DRIFT_MM, abs=0.05)
    assert results["clean_bimanual.h5"]["metrics"]["max_closure_drift_mm"] < 0.05
    assert results["clean_000.h5"]["metrics"]["max_closure_drift_mm"] is None  # no bimanual hold


def test_summary_counts_unreadable_and_failures(audited):
    _, _, summary, text, _ = audited
    assert summary.unreadable == 3
    assert summary.by_status == {"passed": 5, "failed": 4, "unreadable": 3}
    assert summary.failed_checks["collision"] == 1 and summary.failed_checks["read"] == 3
    assert "unreadable episodes: 3" in text and len(text.splitlines()) <= 25


def test_report_json_lists_every_finding(audited):
    out, results, _, _, _ = audited
    rep = json.loads((out / "report.json").read_text())
    assert rep["format"] == "rotri-audit/1"
    assert len(rep["episodes"]) == len(results)
    n_findings = sum(len(d["findings"]) for d in results.values())
    assert sum(len(e["findings"]) for e in rep["episodes"]) == n_findings
    hist = rep["summary"]["histograms"]["min_inter_arm_distance_m"]
    assert sum(hist["counts"]) == 9  # every readable episode (the 3 unreadable have none)
    assert rep["summary"]["min_inter_arm_distance"]["id"].endswith("fault_collision.h5")
    for name in ("hist_inter_arm_distance.png", "hist_closure_drift.png", "worst_00.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # the worst episode (the collision) has a meshcat page, linked from the HTML
    assert "meshcat_00.html" in (out / "report.html").read_text()
    assert "<html" in (out / "meshcat_00.html").read_text()[:2000].lower()


def test_html_opens_in_headless_chromium(audited, tmp_path):
    out, results, _, _, _ = audited
    exe = shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")
    if exe is None:
        pytest.skip("chromium is not installed (make installs it: apt-get install -y chromium)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--no-first-run",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=3000"]
    url = (out / "report.html").resolve().as_uri()
    dom = subprocess.run([exe, *flags, "--dump-dom", url], capture_output=True, text=True, timeout=120).stdout
    # the page's script ran and counted the table rows
    assert f'data-ready="{len(results)}"' in dom
    assert "fault_collision.h5" in dom
    shot = tmp_path / "shot.png"
    subprocess.run([exe, *flags, f"--screenshot={shot}", "--window-size=1200,1600", url],
                   capture_output=True, timeout=120)
    assert shot.exists() and shot.stat().st_size > 10_000


def test_acceleration_of_a_known_parabola():
    """q = a t^2 / 2 has qdd = a exactly; a 1-step jump of d gives d / dt^2."""
    dt = 0.05
    t = np.arange(40) * dt
    q = np.zeros((40, 12))
    q[:, 4] = 0.5 * 7.5 * t ** 2
    f, amax = acceleration_finding(q, dt)
    assert amax == pytest.approx(7.5, rel=1e-9) and f.passed and f.severity == Severity.PASS
    q[:, 4] = 0.5 * 15.0 * t ** 2  # between planned (10) and SDK (20): a warning, still passed
    f, _ = acceleration_finding(q, dt)
    assert f.passed and f.severity == Severity.WARNING and f.where["joint"] == "left_joint5"
    q = np.zeros((40, 12))
    q[25:, 9] = 0.1
    f, amax = acceleration_finding(q, dt)
    assert not f.passed and amax == pytest.approx(0.1 / dt ** 2) and f.step in (24, 25)
    assert f.worst == pytest.approx(20.0 - 40.0)


def test_closure_drift_of_a_hand_built_hold(dual_model):
    """Rigid joint motion of the right arm relative to the left: drift = FK distance."""
    from rotri_exec.ik import tcp_poses
    q = np.repeat(dual_model.home[None], 10, 0)
    q[5:, 6] += 0.01  # right joint 1 turns: the right TCP moves ~ r * 0.01
    held = np.full((10, 2), -1)
    held[2:] = 0
    mm, deg = closure_drift(dual_model, q, held)
    assert np.all(np.isnan(mm[:2])) and np.allclose(mm[2:5], 0.0, atol=1e-9)
    p = tcp_poses(dual_model, q)
    expected = 1e3 * np.linalg.norm(p[9, 1, :3] - p[2, 1, :3])
    assert mm[9] == pytest.approx(expected, rel=1e-6) and deg[9] == pytest.approx(np.degrees(0.01), rel=1e-6)


def test_proposals_file(tmp_path, dual_model, factory):
    """JSON-lines proposals: a reachable one (IK, then checks) passes; an unreachable one is ik_failed."""
    from rotri_exec.audit.synthetic import Generator
    from rotri_exec.formats import proposal_to_dict
    from rotri_exec.ik import tcp_poses
    from rotri_exec.types import ArmTrajectory, Proposal, RobotStateIn

    ep = Generator(dual_model, T=30).clean(0)
    tcp = tcp_poses(dual_model, ep.q)

    def prop(tcp):
        return Proposal(RobotStateIn.create(ep.q[0]), ArmTrajectory.create(tcp[:, 0], np.ones(30)),
                        ArmTrajectory.create(tcp[:, 1], np.ones(30)), dt=0.05)
    far = tcp.copy()
    far[10:, 0, 0] += 2.0  # 2 m beyond the reach
    path = tmp_path / "props.jsonl"
    path.write_text(json.dumps(proposal_to_dict(prop(tcp))) + "\n" + json.dumps(proposal_to_dict(prop(far))) + "\n")
    out = tmp_path / "rep"
    AuditRunner(AuditConfig(), progress=False, checker_factory=factory).run([path], out)
    res = {d["id"]: d for d in iter_results(out)}
    assert res["props.jsonl:1"]["status"] == AuditStatus.PASSED.value
    bad = res["props.jsonl:2"]
    assert bad["status"] == AuditStatus.IK_FAILED.value and bad["findings"][0]["step"] == 10


@pytest.mark.slow
def test_plan_reports_what_projection_changes(dataset, tmp_path):
    """--plan: a clean episode is unchanged; the closure drift is projected away at its step."""
    pytest.importorskip("rotri_exec.pipeline")
    from rotri_exec.audit.episode import EpisodeAuditor
    from rotri_exec.episodes import list_refs

    root, manifest = dataset
    auditor = EpisodeAuditor(AuditConfig(plan=True, plan_timeout_s=20.0))
    refs = {Path(r.id).name: r for r in list_refs([root])}
    clean = auditor.audit(refs["clean_000.h5"])
    assert clean.plan["status"] == "unchanged" and clean.plan["max_ee_deviation_mm"] == 0.0
    assert clean.status == AuditStatus.PASSED and clean.finding("plan").passed
    drift = auditor.audit(refs["fault_closure_drift.h5"])
    assert drift.plan["status"] == "projected" and drift.plan["feasible_after"] is True
    assert drift.plan["deviation_step"] == manifest["k"]
    # the projection splits the 6 mm drift between the arms: each TCP moves by less than the drift
    assert 0.5 < drift.plan["max_ee_deviation_mm"] < 6.0
    # whatever the executor does with a joint-limit violation (at the time of writing its
    # projection did not return), the audit gets an answer within the limit and goes on
    lim = auditor.audit(refs["fault_joint_limits.h5"])
    assert lim.plan["status"] in ("projected", "replanned", "infeasible", "timeout", "error")
    again = auditor.audit(refs["clean_001.h5"])
    assert again.plan["status"] == "unchanged"
