"""``rotri-exec demo``: the main job on the embedded default scene.

The bundled proposal (rotri_exec/data/proposal_tray_lift.json, made by
examples/make_demo_proposal.py) lifts the default scene's tray with both arms; as
proposed, the arms graze each other and the closure drifts by 5 mm. The demo runs it
through the executor and the kinematic simulation and prints what was wrong, what the
executor changed, the plan's duration and stage timings, and whether the tray was lifted.
No server or network is needed.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rotri_exec.backends import KinematicSim
from rotri_exec.rotri import relative_pose
from rotri_exec.tasks.base import WORLDS

DATA = Path(__file__).resolve().parent.parent / "data" / "proposal_tray_lift.json"
LIFT_SUCCESS = 0.15  # [m] the tray counts as lifted 15 cm above where it stood


def add_parser(sub):
    p = sub.add_parser("demo", help="run the bundled tray-lift proposal through the executor and the simulation",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", default="out/demo", help="folder for plan.json and plan.html (default out/demo)")
    p.add_argument("--proposal", default=str(DATA), help="another rotri-proposal/1 file to run instead")
    p.add_argument("--no-html", action="store_true", help="do not write the meshcat HTML page")
    p.add_argument("--world", choices=WORLDS, default="kinematic",
                   help="where the plan is executed: the kinematic simulation (grasp rules) or MuJoCo "
                        "contact physics (default kinematic)")
    return p


def _drift(model, q, hold) -> float:
    """Largest change of the left -> right TCP position over the hold steps [m]."""
    from rotri_exec.ik import tcp_poses  # CLI start-up: IK compiles its kernel on load

    tcp = tcp_poses(model, q[hold])
    rel = relative_pose(tcp[:, 0], tcp[:, 1])
    return float(np.linalg.norm(rel[:, :3] - rel[0, :3], axis=1).max())


def _failed_lines(report) -> list[str]:
    lines = []
    for c in report.checks:
        if not c.passed:
            where = ", ".join(f"{k} {v}" for k, v in (c.where or {}).items() if v is not None)
            value = (f"margin {c.worst:.3g} x tolerance" if c.unit == "1"
                     else f"worst {1e3 * c.worst:.1f} mm" if c.unit == "m" else f"worst {c.worst:.4g} {c.unit}")
            lines.append(f"    - {c.name}: {value} ({where})")
    return lines


def run(args) -> int:
    # CLI start-up: the executor stack loads when the command runs, not for --help
    from rotri_exec.formats import dumps, load_file, proposal_from_dict
    from rotri_exec.pipeline import Executor, default_scene

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    proposal = proposal_from_dict(load_file(args.proposal))
    executor = Executor()
    scene = proposal.scene or default_scene(executor.model)
    print("rotri-exec demo: dual xArm6, default scene, bimanual tray lift")
    print(f"  proposal: {proposal.T} dense steps at dt = {proposal.dt} s, "
          f"{0 if proposal.keyposes is None else len(proposal.keyposes.index)} keyposes, object '{proposal.object}'")
    plan = executor.plan(proposal, scene=scene)
    before = plan.report_before
    print("  what was wrong with the proposal:")
    bad = _failed_lines(before) if before is not None else []
    print("\n".join(bad) if bad else "    nothing: it was feasible as proposed")
    print(f"  what the executor did: {plan.status.value}" + (f" - {plan.reason}" if plan.reason else ""))
    if plan.status.value in ("projected", "replanned"):
        print(f"    max TCP deviation from the proposal: {1e3 * plan.max_ee_deviation:.1f} mm"
              + (f" (step {plan.deviation_step})" if plan.deviation_step is not None else ""))
    if plan.report_after is not None:
        col = plan.report_after.check("collision")
        if col is not None:
            print(f"    after: min distance {1e3 * col.worst:.1f} mm ({'free' if col.passed else 'COLLIDING'})")
        hold = np.flatnonzero((proposal.grippers() < 0.5).all(axis=1))
        if len(hold) > 1 and plan.path is not None and len(plan.path) == proposal.T:
            ik = executor.ik.solve(proposal.targets(), proposal.state.q).q
            print(f"    closure drift over the bimanual hold: proposed {1e3 * _drift(executor.model, ik, hold):.1f} mm,"
                  f" planned {1e3 * _drift(executor.model, plan.path, hold):.2f} mm (tolerance 2 mm)")
    (out / "plan.json").write_text(dumps(plan.to_dict()))
    print(f"  plan: {out / 'plan.json'}")
    if not plan.feasible:
        print(plan.summary())
        print("  the executor refused the proposal: FAILURE")
        return 1
    print(f"  duration {plan.duration:.2f} s at {plan.timed.rate_hz:g} Hz; stage timings: "
          + ", ".join(f"{k} {v:.1f} ms" for k, v in plan.timings_ms.items()))
    if args.world == "mujoco":
        # CLI start-up: MuJoCo loads only for --world mujoco
        from rotri_exec.backends.mujoco_sim import MujocoSim

        backend = MujocoSim(executor.model, scene)
    else:
        backend = KinematicSim(executor.model, scene)
    with backend as sim:
        rep = sim.execute(plan.timed)
    z0 = float(scene.object(proposal.object).pose[2]) if proposal.object else 0.0
    z1 = float(np.asarray(rep.final_object_poses[proposal.object])[2]) if proposal.object else 0.0
    lifted = z1 - z0
    events = ", ".join(f"{e.kind}" + (f" {e.object}" if e.object else "") + (f" ({e.arm})" if e.arm else "")
                       + f" at {e.t:.2f} s" for e in rep.events if e.kind != "gripper") or "none"
    print(f"  {args.world} world: events: {events}")
    physics = rep.details if args.world == "mujoco" else None
    if physics:
        tr = physics["tracking"]
        print(f"    mujoco {physics['mujoco']}: tracking error max {1e3 * tr['tcp_max']:.1f} mm at the TCP, "
              f"{1e3 * tr['joint_max']:.1f} mrad at the joints; executed collisions "
              f"{len(physics['collisions'])}; drops {len(physics['drops'])}")
    if not args.no_html:
        from rotri_exec.viz import export_plan_html  # CLI start-up: meshcat, only for the page

        path = export_plan_html(executor.model, plan, proposal, scene, out / "plan.html")
        print(f"  meshcat page: {path}")
    ok = lifted > LIFT_SUCCESS and not (physics and (physics["collisions"] or physics["drops"]))
    print(f"  tray lifted by {100 * lifted:.1f} cm: {'SUCCESS' if ok else 'FAILURE'}")
    return 0 if ok else 1
