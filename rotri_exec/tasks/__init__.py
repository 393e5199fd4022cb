"""Bimanual tasks, scripted experts and demonstration data for the dual xArm6 (numpy only).

``get_task(name)`` returns a task; ``run_expert(task, task.sample(seed), model)`` runs its
scripted expert on the task's kinematic world (:mod:`rotri_exec.tasks.world`), every motion
planned by the project's Executor (:mod:`rotri_exec.tasks.executor_backend`);
:mod:`rotri_exec.tasks.recording` renders the observations and writes the
``rotri-episode/1`` HDF5 file; :mod:`rotri_exec.tasks.dataset` runs many seeds in workers
and writes the dataset card (``rotri-exec demos``).
"""

from rotri_exec.tasks.base import Coordination, Segment, Task, TaskInstance
from rotri_exec.tasks.registry import get_task, task_names

__all__ = ["Coordination", "Segment", "Task", "TaskInstance", "get_task", "task_names"]
