"""The task registry: name -> Task class."""

from __future__ import annotations

from rotri_exec.exceptions import NotFound
from rotri_exec.tasks.base import Task


def _tasks() -> dict[str, type[Task]]:
    from rotri_exec.tasks.handover_item import HandoverItem
    from rotri_exec.tasks.lift_tray import LiftTray

    classes = [LiftTray, HandoverItem]
    try:  # the other tasks, as they land
        from rotri_exec.tasks.lift_ball import LiftBall
        classes.append(LiftBall)
    except ImportError:
        pass
    try:
        from rotri_exec.tasks.push_buttons import PushButtons
        classes.append(PushButtons)
    except ImportError:
        pass
    try:
        from rotri_exec.tasks.put_item_in_drawer import PutItemInDrawer
        classes.append(PutItemInDrawer)
    except ImportError:
        pass
    try:
        from rotri_exec.tasks.lift_lid import LiftLid
        classes.append(LiftLid)
    except ImportError:
        pass
    return {c.name: c for c in classes}


def task_names() -> tuple[str, ...]:
    return tuple(sorted(_tasks()))


def get_task(name: str) -> Task:
    """A task by name (raises NotFound listing the valid names)."""
    tasks = _tasks()
    if name not in tasks:
        raise NotFound("task", name, tasks)
    return tasks[name]()
