"""Closed-loop evaluation of RoTri-Diff through the executor in the kinematic task simulation.

* :mod:`policy.evaluation.convert`: demonstrations (``rotri-exec demos``) -> the training
  layout the policy's dataset reads (``obs/points`` per step, ``obs/f0`` of the object).
* :mod:`policy.evaluation.observe`: the policy's :class:`~policy.inference.Observation` of a
  live :class:`~rotri_exec.tasks.world.World` (same cameras / crop / F0 rule as the recorder).
* :mod:`policy.evaluation.loop`: propose -> plan -> execute until the next keypose, per episode.
* :mod:`policy.evaluation.metrics`: per-task aggregation, results JSON and stdout table.
"""
