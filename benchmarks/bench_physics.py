"""Physics speed: a timed plan executed by MujocoSim against raw MuJoCo stepping.

- MujocoSim: the bundled demo plan (3 s, both arms lifting the tray) streamed at 100 Hz
  with contact scanning, holds and tracking per sample; and the expert's first motion of a
  task scene (put_item_in_drawer: cabinet, drawer on its rail, item).
- Baseline: mj_step alone on the same models for the same simulated time (no Python per
  step beyond the call), i.e. what the engine costs.

Goal: >= 20x real time for the dual arm and a task's objects on one core.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import mujoco
import numpy as np
from _common import row

from rotri_exec.backends.mujoco_sim import MujocoSim
from rotri_exec.formats import load_file, proposal_from_dict
from rotri_exec.pipeline import Executor, default_scene
from rotri_exec.tasks.physics import task_mjcf
from rotri_exec.tasks.registry import get_task
from rotri_exec.timing import TimeParameterizer
from rotri_exec.types import JointTrajectory

ROOT = Path(__file__).resolve().parent.parent


def raw_rate(xml: str, seconds: float) -> float:
    """Simulated seconds per wall second of plain mj_step."""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    n = int(seconds / m.opt.timestep)
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, d)
    return seconds / (time.perf_counter() - t0)


def main() -> None:
    ex = Executor()
    proposal = proposal_from_dict(load_file(ROOT / "examples" / "proposal_tray_lift.json"))
    scene = proposal.scene or default_scene(ex.model)
    plan = ex.plan(proposal, scene=scene)
    print(f"physics (mujoco {mujoco.__version__}, timestep 2 ms, one core)")
    sim_s = plan.duration + MujocoSim(ex.model, scene).config.settle_s
    best = 0.0
    for _ in range(3):
        with MujocoSim(ex.model, scene) as sim:
            rep = sim.execute(plan.timed)
        best = max(best, sim_s / rep.wall_s)
    raw = max(raw_rate(MujocoSim(ex.model, scene).xml, sim_s) for _ in range(3))
    row("demo plan (tray lift) in MujocoSim", f"{best:.1f}x real time",
        f"goal >= 20x; raw mj_step (baseline) {raw:.1f}x")

    task = get_task("put_item_in_drawer")
    inst = task.sample(0)
    xml = task_mjcf(task, inst, ex.model)
    q = ex.model.home.copy()
    target = q.copy()
    target[6] += 0.3  # the right arm turns towards the drawer
    path = JointTrajectory(np.linspace(q, target, 20), np.ones((20, 2)), None)
    timed = TimeParameterizer(ex.model).parameterize(path).timed
    best = 0.0
    for _ in range(3):
        sim = MujocoSim(ex.model, config=None, q0=q, xml=xml, bodies=tuple(inst.bodies))
        with sim:
            rep = sim.execute(timed)
        best = max(best, (timed.duration + sim.config.settle_s) / rep.wall_s)
    raw = max(raw_rate(xml, timed.duration + 0.5) for _ in range(3))
    row("put_item_in_drawer scene, one motion", f"{best:.1f}x real time",
        f"goal >= 20x; raw mj_step (baseline) {raw:.1f}x")


if __name__ == "__main__":
    main()
