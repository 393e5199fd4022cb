"""The compiled TOPP-RA (the default solver) against toppra's own on the hard-case suite.

Every path of the timing hard cases (random walks with duplicates, stalls, reversals, tiny
steps, right-angle corners and gripper toggles), the wiggly 50-waypoint paths and the
executor's paths of the bundled and hard-case proposals is timed by both solvers: the same
status, durations within 0.1 %, and the compiled solver's trajectory within every limit at
every controller sample and on a 2 kHz clock between them.
"""

from pathlib import Path

import numpy as np
import pytest
from test_timing_hard_cases import hard_path
from timing_paths import wiggly_path

from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.timing import TimeParameterizer, TimingConfig
from rotri_exec.timing.sampling import sample
from rotri_exec.timing.verify import check_limits
from rotri_exec.types import JointTrajectory

ROOT = Path(__file__).resolve().parent.parent
PROPOSALS = [ROOT / "examples" / "proposal_tray_lift.json", ROOT / "examples" / "proposal_go_around.json",
             *sorted((ROOT / "tests" / "hard_cases").glob("*.json"))]


def test_compiled_is_the_default():
    assert TimingConfig().solver == "compiled"


@pytest.fixture(scope="module")
def timers(dual_model):
    return {s: TimeParameterizer(dual_model, TimingConfig(solver=s)) for s in ("toppra", "compiled")}


@pytest.fixture(scope="module")
def proposal_paths(dual_model):
    from rotri_exec.pipeline import Executor

    ex = Executor(dual_model)
    out = []
    for f in PROPOSALS:
        p = proposal_from_dict(load_file(f))
        p2, _, ik = ex.solve_ik(p, p.state)
        out.append((f.stem, JointTrajectory(ik.q, p2.grippers(), p2.dt)))
    return out


def _parity(dual_model, timers, path):
    a = timers["toppra"].parameterize(path)
    b = timers["compiled"].parameterize(path)
    assert a.status == b.status, (a.reason, b.reason)
    if not b.ok:
        return False
    assert b.duration == pytest.approx(a.duration, rel=1e-3)
    cfg = timers["compiled"].config
    vel = np.broadcast_to(np.asarray(cfg.velocity, float), (12,))
    acc = np.broadcast_to(np.asarray(cfg.acceleration, float), (12,))
    tol = 1.0 + cfg.limit_tolerance
    lim = check_limits(b.timed, vel, acc, dual_model)
    assert lim.vel_ratio <= tol and lim.acc_ratio <= tol
    assert lim.outside_joint_limits == 0 and lim.gripper_in_motion == 0
    pieces, _, _ = timers["compiled"]._time_segments(path.q, path.gripper, None)
    fine = sample(pieces, 2000.0)
    assert np.all(np.abs(fine.qd) <= vel * tol) and np.all(np.abs(fine.qdd) <= acc * tol)
    np.testing.assert_allclose(b.timed.q[0], a.timed.q[0], atol=1e-12)
    np.testing.assert_allclose(b.timed.q[-1], a.timed.q[-1], atol=1e-12)
    return True


@pytest.mark.parametrize("seed", range(40))
def test_hard_cases_time_alike(dual_model, timers, seed):
    _parity(dual_model, timers, hard_path(dual_model.home, seed))


@pytest.mark.parametrize("seed", range(3))
def test_wiggly_paths_time_alike(dual_model, timers, seed):
    assert _parity(dual_model, timers, JointTrajectory.create(wiggly_path(dual_model.home, seed=seed)))


def test_proposal_paths_time_alike(dual_model, timers, proposal_paths):
    assert sum(_parity(dual_model, timers, path) for _, path in proposal_paths) >= 2
