"""A task instance as one MuJoCo scene: the dual xArm6, the table and the task's bodies.

Every body of a :class:`~rotri_exec.tasks.base.TaskInstance` becomes a MuJoCo body at its
pose with one geom per part (named after the part, as in the executor's scene). A movable
body is free (a ``freejoint``) unless its task gives it a joint; a static body is fixed
unless its task gives it one. What a task's mechanism needs is declared by the task
(:meth:`Task.physics`) as data:

* :class:`Slide`: a prismatic joint along an axis of the body's frame, with a range, a
  spring (stiffness and rest position) and damping: a drawer on its rail, a
  spring-loaded button cap;
* :class:`BodyPhysics`: the joint, a mass (default: the parts' volume times
  ``ObjectPhysics.density``) and a friction coefficient;
* :class:`Adhesion`: a body that sticks to what it touches up to a force (MuJoCo's
  adhesion actuator): a tight lid on its jar.

``rotri-exec tasks export-mjcf --task T OUT.xml`` writes this document.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from robots.mjcf import dual_mjcf, fmt
from rotri_exec.backends.mujoco_scene import ObjectPhysics, geom_attrs, table_geom, volume, wxyz
from rotri_exec.exceptions import ConfigError
from rotri_exec.model import DualArmModel
from rotri_exec.tasks.base import Body, Task, TaskInstance

# contact time constant and damping ratio of the bodies' geoms: stiff (two physics steps), so
# that a body pressed by its own weight or an adhesion sinks less than a millimetre
SOLREF = "0.004 1"
ADHESION_REACH = 0.005  # [m]


@dataclass(frozen=True)
class Slide:
    """A prismatic joint along ``axis`` (in the body's frame) [m].

    ``range`` bounds the travel from the body's sampled pose; the spring pulls towards
    ``spring_ref`` with ``stiffness`` [N/m] (a ``spring_ref`` beyond the range preloads it
    against the limit, as a button's spring does); ``damping`` [N s/m].
    """

    axis: tuple[float, float, float]
    range: tuple[float, float]
    stiffness: float = 0.0
    spring_ref: float = 0.0
    damping: float = 1.0

    def __post_init__(self):
        if not self.range[0] < self.range[1]:
            raise ConfigError(f"Slide range must be increasing. Got {self.range}")
        if np.linalg.norm(self.axis) < 1e-9:
            raise ConfigError("Slide axis must be non-zero")


@dataclass(frozen=True)
class BodyPhysics:
    """Physics of one body: its joint (None: free when movable, fixed when static), mass [kg]
    (None: volume times density), friction (None: the default) and the bodies it passes
    through (a button cap sinking into its housing)."""

    joint: Slide | None = None
    mass: float | None = None
    friction: float | None = None
    exclude: tuple[str, ...] = ()


@dataclass(frozen=True)
class Adhesion:
    """``body`` sticks to what it touches with up to ``force`` [N] (normal pull)."""

    body: str
    force: float


def _body(b: Body, spec: BodyPhysics, physics: ObjectPhysics, indent: str, sticky: bool = False) -> list[str]:
    lines = [f'{indent}<body name="{b.name}" pos="{fmt(b.pose[:3])}" quat="{fmt(wxyz(b.pose[3:]))}">']
    if spec.joint is not None:
        j = spec.joint
        lines.append(f'{indent}  <joint name="{b.name}_slide" type="slide" axis="{fmt(j.axis)}" '
                     f'range="{j.range[0]:.17g} {j.range[1]:.17g}" stiffness="{j.stiffness:g}" '
                     f'springref="{j.spring_ref:.17g}" damping="{j.damping:g}" solreflimit="{SOLREF}"/>')
    elif b.movable:
        lines.append(f"{indent}  <freejoint/>")
    vols = np.array([volume(p.shape) for p in b.parts])
    mass = spec.mass if spec.mass is not None else physics.density * float(vols.sum())
    friction = spec.friction if spec.friction is not None else physics.friction
    # an adhesive body's contacts are found ADHESION_REACH before they touch (margin = gap): the
    # adhesion acts through them without the solver pushing the body away at that distance
    reach = f' margin="{ADHESION_REACH:g}" gap="{ADHESION_REACH:g}"' if sticky else ""
    for p, v in zip(b.parts, vols):
        rgba = (*p.color, 1.0)
        lines.append(f'{indent}  <geom name="{p.name}" {geom_attrs(p.shape)} pos="{fmt(p.offset[:3])}" '
                     f'quat="{fmt(wxyz(p.offset[3:]))}" mass="{mass * v / vols.sum():.6g}" condim="4" solref="{SOLREF}" '
                     f'friction="{friction:g} 0.01 0.0002" rgba="{fmt(rgba)}"{reach}/>')
    lines.append(f"{indent}</body>")
    return lines


def task_mjcf(task: Task, inst: TaskInstance, model: DualArmModel, physics: ObjectPhysics | None = None) -> str:
    """The whole scene of ``inst`` (robot, table, bodies, the task's mechanisms) as MJCF."""
    physics = physics or ObjectPhysics()
    specs = task.physics(inst)
    unknown = sorted(set(specs) - set(inst.bodies))
    if unknown:
        raise ConfigError(f"task {task.name!r} gives physics for unknown bodies {unknown}")
    xml = dual_mjcf(model.base_placements["left"], model.base_placements["right"])
    xml = xml.replace('<mujoco model="dual_xarm6">', f'<mujoco model="{task.name}_seed{inst.seed}">', 1)
    parts = table_geom(model, physics)
    stick = tuple(task.adhesions(inst))
    sticky = {a.body for a in stick}
    for name, b in inst.bodies.items():
        parts += _body(b, specs.get(name, BodyPhysics()), physics, "    ", name in sticky)
    xml = xml.replace("  </worldbody>", "\n".join(parts) + "\n  </worldbody>", 1)
    excl = [f'    <exclude body1="{name}" body2="{other}"/>' for name, spec in specs.items() for other in spec.exclude]
    if excl:
        xml = xml.replace("  </contact>", "\n".join(excl) + "\n  </contact>", 1)
    if stick:
        lines = [f'    <adhesion name="{a.body}_adhesion" body="{a.body}" ctrlrange="0 1" gain="{a.force:g}"/>'
                 for a in stick]
        xml = xml.replace("  </actuator>", "\n".join(lines) + "\n  </actuator>", 1)
    return xml
