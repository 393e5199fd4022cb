"""The task registry: name -> Task class."""

from __future__ import annotations

from rotri_exec.exceptions import NotFound
from rotri_exec.tasks.base import Task
from rotri_exec.tasks.handover_item import HandoverItem
from rotri_exec.tasks.lift_ball import LiftBall
from rotri_exec.tasks.lift_lid import LiftLid
from rotri_exec.tasks.lift_tray import LiftTray
from rotri_exec.tasks.push_buttons import PushButtons
from rotri_exec.tasks.put_item_in_drawer import PutItemInDrawer

TASKS: dict[str, type[Task]] = {c.name: c for c in (LiftTray, HandoverItem, LiftBall, PushButtons,
                                                     PutItemInDrawer, LiftLid)}


def task_names() -> tuple[str, ...]:
    return tuple(sorted(TASKS))


def get_task(name: str) -> Task:
    """A task by name (raises NotFound listing the valid names)."""
    if name not in TASKS:
        raise NotFound("task", name, TASKS)
    return TASKS[name]()
