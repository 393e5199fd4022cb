"""A generated ``rotri-episode/1`` dataset with known planted faults (tests, benchmarks).

Clean episodes are smooth minimum-jerk joint paths of the dual model from its home
configuration (verified collision-free and within every limit by the checker when one
is given), a rigid bimanual lift of a bar held by both grippers, and a TCP-only copy of a
clean path (so the audit solves IK). Faulty episodes each plant one fault at a known
step:

==================  ============================================================
``collision``       both arms swing towards each other (joint 1), deepest at step k
``closure_drift``   bimanual bar lift whose right TCP drifts 6 mm along the bar
                    and back, worst at step k (tolerance 2 mm)
``joint_limits``    left joint 6 swings past its +2 pi limit, furthest at step k
``joint_velocity``  a 0.3 rad step of right joint 1 between steps k-1 and k
                    (6 rad/s at 20 Hz; also a joint-acceleration spike there)
``corrupt``         a truncated HDF5 file
``nan``             NaN in q at step k
``missing_field``   no ``gripper`` dataset
==================  ============================================================
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from rotri_exec.episodes import Episode, write_episode
from rotri_exec.ik import TrajectoryIK, tcp_poses
from rotri_exec.types import JointTrajectory

log = logging.getLogger(__name__)

RATE_HZ = 20.0
BAR_SIZE = (0.03, 0.64, 0.03)  # [m] along world x, y, z at the start pose
DRIFT_MM = 6.0


def min_jerk(T: int, k0: int, k1: int) -> np.ndarray:
    """[T] 0 before k0, a minimum-jerk rise to 1 at k1, 1 after."""
    t = np.arange(T, dtype=float)
    tau = np.clip((t - k0) / max(k1 - k0, 1), 0.0, 1.0)
    return tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)


def bump(T: int, k: int, width: int) -> np.ndarray:
    """[T] 0 ... rising smoothly to exactly 1 at step k ... back to 0 (min-jerk both ways)."""
    up = min_jerk(T, k - width, k)
    down = 1.0 - min_jerk(T, k, k + width)
    return np.where(np.arange(T) <= k, up, down)


def _tray(model, T):
    for o in model.scene_data.get("objects", []):
        return {o["name"]: (o["shape"], np.repeat(np.asarray(o["pose"], float)[None], T, 0))}
    return {}


@dataclass(frozen=True)
class Planted:
    """A planted fault: the episode id, the check that must fail, the step(s) it is worst at."""

    id: str
    check: str
    steps: tuple[int, ...]


class Generator:
    """Builds clean and faulty episodes for the dual xArm6 default scene.

    Args:
        model: the dual-arm model.
        T: steps per episode (at 20 Hz).
        checker: optional checker; clean paths it rejects are drawn again.
    """

    def __init__(self, model, T: int = 60, checker=None, seed: int = 0):
        self.model = model
        self.T = T
        self.k = T // 2
        self.checker = checker
        self.rng = np.random.default_rng(seed)

    # ---- clean ------------------------------------------------------------------
    def _is_clean(self, ep: Episode, q: np.ndarray) -> bool:
        if not np.all(self.model.within_limits(q)):
            return False
        if self.checker is None:
            return True
        rep = self.checker.evaluate(JointTrajectory(q, ep.gripper, ep.dt), ep.scene_at(0), None)
        return bool(rep.feasible) and not any(getattr(c, "near_miss", False) for c in rep.checks)

    def clean(self, i: int, tries: int = 20) -> Episode:
        """A random smooth path from home to a nearby configuration and back."""
        m, T = self.model, self.T
        for _ in range(tries):
            goal = m.home + self.rng.uniform(-0.35, 0.35, 12) * np.array([1, 0.6, 0.6, 1, 0.8, 1] * 2)
            s = bump(T, self.k, self.k - 2)
            q = m.home[None] + s[:, None] * (goal - m.home)[None]
            g = np.ones((T, 2))
            ep = Episode.create(q=q, gripper=g, rate_hz=RATE_HZ, objects=_tray(m, T), task="synthetic",
                                instruction="move around", seed=i, success=True, keyposes=[self.k, T - 1])
            if self._is_clean(ep, q):
                return ep
        raise RuntimeError(f"no clean random path found in {tries} tries")

    def _bar_start(self):
        """Both TCPs pointing down at home, turned so that a bar along world y lies between the pads."""
        q0 = self.model.home.copy()
        q0[5] = q0[11] = np.pi / 2
        tcp = tcp_poses(self.model, q0[None])[0]
        centre = 0.5 * (tcp[0, :3] + tcp[1, :3])
        return q0, tcp, np.concatenate([centre, [0, 0, 0, 1.0]])

    def bimanual(self, drift_mm: float = 0.0) -> tuple[Episode, np.ndarray]:
        """Both grippers hold a bar and lift it 10 cm; the right TCP optionally drifts (bump at k)."""
        m, T = self.model, self.T
        q0, tcp0, bar0 = self._bar_start()
        lift = 0.10 * min_jerk(T, 2, T - 3)
        targets = np.repeat(tcp0[None], T, 0)
        targets[:, :, 2] += lift[:, None]
        targets[:, 1, 1] += 1e-3 * drift_mm * bump(T, self.k, self.k - 4)
        res = TrajectoryIK(m).solve(targets, q0)
        if not res.ok:
            raise RuntimeError("IK failed for the bimanual bar lift: " + res.summary())
        bar = np.repeat(bar0[None], T, 0)
        bar[:, 2] += lift
        ep = Episode.create(q=res.q, gripper=np.zeros((T, 2)), rate_hz=RATE_HZ,
                            objects={"bar": ({"type": "box", "size": list(BAR_SIZE)}, bar)},
                            held=np.zeros((T, 2), int), object="bar", task="lift_bar",
                            instruction="lift the bar with both hands", seed=0, success=True, keyposes=[T - 1])
        return ep, res.q

    # ---- faults -----------------------------------------------------------------
    def collision(self) -> Episode:
        m, T = self.model, self.T
        q = np.repeat(m.home[None], T, 0)
        s = bump(T, self.k, self.k - 2)
        q[:, 0] -= 0.9 * s
        q[:, 6] += 0.9 * s
        return Episode.create(q=q, gripper=np.ones((T, 2)), rate_hz=RATE_HZ, objects=_tray(m, T), task="synthetic")

    def joint_limit(self) -> Episode:
        m, T = self.model, self.T
        q = np.repeat(m.home[None], T, 0)
        q[:, 5] = 5.6 + 0.8 * bump(T, self.k, self.k - 2)  # limit 2 pi = 6.283
        return Episode.create(q=q, gripper=np.ones((T, 2)), rate_hz=RATE_HZ, objects=_tray(m, T), task="synthetic")

    def velocity_spike(self, base: Episode) -> Episode:
        q = base.q.copy()
        q[self.k:, 6] -= 0.3  # right joint 1 turns away from the left arm in one step
        return Episode.create(q=q, gripper=base.gripper, rate_hz=RATE_HZ, objects=dict(base.objects),
                              task="synthetic")

    def write(self, out_dir: str | Path, n_clean: int = 3) -> dict:
        """Write the dataset; returns (and writes ``planted.json``) the expected findings."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        k = self.k
        clean = [self.clean(i) for i in range(n_clean)]
        ids = []
        for i, ep in enumerate(clean):
            write_episode(out / f"clean_{i:03d}.h5", ep)
            ids.append(f"clean_{i:03d}.h5")
        lift, _ = self.bimanual(0.0)
        write_episode(out / "clean_bimanual.h5", lift)
        tcp_only = Episode.create(tcp=tcp_poses(self.model, clean[0].q), q_start=clean[0].q[0],
                                  gripper=clean[0].gripper, rate_hz=RATE_HZ, objects=dict(clean[0].objects))
        write_episode(out / "clean_tcp_only.h5", tcp_only)
        ids += ["clean_bimanual.h5", "clean_tcp_only.h5"]
        drift, _ = self.bimanual(DRIFT_MM)
        write_episode(out / "fault_closure_drift.h5", drift)
        write_episode(out / "fault_collision.h5", self.collision())
        write_episode(out / "fault_joint_limits.h5", self.joint_limit())
        write_episode(out / "fault_joint_velocity.h5", self.velocity_spike(clean[0]))
        path = write_episode(out / "fault_corrupt.h5", clean[1 % n_clean], compression=None)
        data = path.read_bytes()
        path.write_bytes(data[: len(data) // 2])
        path = write_episode(out / "fault_nan.h5", clean[0])
        with h5py.File(path, "a") as f:
            q = f["q"][()]
            q[k, 2] = np.nan
            f["q"][...] = q
        path = write_episode(out / "fault_missing_field.h5", clean[0])
        with h5py.File(path, "a") as f:
            del f["gripper"]
        planted = [Planted("fault_collision.h5", "collision", (k,)),
                   Planted("fault_closure_drift.h5", "rotri_closure", (k,)),
                   Planted("fault_joint_limits.h5", "joint_limits", (k,)),
                   Planted("fault_joint_velocity.h5", "joint_velocity", (k,)),
                   Planted("fault_joint_velocity.h5", "joint_acceleration", (k - 1, k)),
                   Planted("fault_corrupt.h5", "read", ()),
                   Planted("fault_nan.h5", "read", (k,)),
                   Planted("fault_missing_field.h5", "read", ())]
        manifest = {"clean": ids, "planted": [p.__dict__ | {"steps": list(p.steps)} for p in planted],
                    "T": self.T, "rate_hz": RATE_HZ, "k": k}
        (out / "planted.json").write_text(json.dumps(manifest, indent=1))
        return manifest
