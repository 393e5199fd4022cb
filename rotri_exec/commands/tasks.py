"""``rotri-exec tasks``: the task library (list the tasks; export a task's scene as MJCF)."""

from __future__ import annotations

import argparse
from pathlib import Path

from rotri_exec.exceptions import InvalidInput
from rotri_exec.model import DualArmModel
from rotri_exec.tasks.physics import task_mjcf
from rotri_exec.tasks.registry import get_task, task_names


def add_parser(sub):
    p = sub.add_parser("tasks", help="the bimanual task library: list, export-mjcf",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="examples:\n  rotri-exec tasks list\n"
                              "  rotri-exec tasks export-mjcf --task put_item_in_drawer --seed 3 out/drawer.xml")
    verbs = p.add_subparsers(dest="verb", metavar="VERB")
    verbs.add_parser("list", help="the task names, their coordination and decision budget")
    ex = verbs.add_parser("export-mjcf", help="one sampled scene of a task (robot, table, bodies, mechanisms) as "
                                              "one loadable MJCF file",
                          formatter_class=argparse.RawDescriptionHelpFormatter,
                          epilog="example:\n  rotri-exec tasks export-mjcf --task lift_tray out/lift_tray.xml\n"
                                 "  python -c \"import mujoco; mujoco.MjModel.from_xml_path('out/lift_tray.xml')\"")
    ex.add_argument("--task", required=True, help="task name (an unknown name lists the known tasks)")
    ex.add_argument("--seed", type=int, default=0, help="the instance's seed (default 0)")
    ex.add_argument("out", help="the MJCF file to write (its folder must exist)")
    return p


def run(args) -> int:
    if args.verb == "list" or args.verb is None:
        for name in task_names():
            t = get_task(name)
            print(f"{name:<20s} {t.coordination.value:<13s} decision budget {t.decision_budget}")
        return 0
    task = get_task(args.task)  # NotFound (exit 2) lists the tasks
    out = Path(args.out)
    if not out.parent.is_dir():
        raise InvalidInput("out", f"the folder {str(out.parent)!r} does not exist")
    if out.is_dir():
        raise InvalidInput("out", f"{str(out)!r} is a folder; give a file name such as {out / (task.name + '.xml')}")
    out.write_text(task_mjcf(task, task.sample(args.seed), DualArmModel.load()))
    print(f"wrote {out} ({task.name}, seed {args.seed})")
    return 0
