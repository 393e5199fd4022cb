"""The episode format ``rotri-episode/1``: one HDF5 file per episode, plus readers.

Layout of one file (the ALOHA/ACT convention; /work/shared/design.md "Episodes")::

    /                      attrs: format = "rotri-episode/1", robot, task, instruction,
                                  rate_hz [Hz], seed, success, object (optional: the
                                  manipulated object), scene (optional: a rotri-scene/1
                                  dict as JSON, placing the bases; absent = default)
    q         [T, 12]      joint positions [rad], left joint1..6 then right (optional
                           where tcp is given; then audits solve IK)
    tcp       [T, 2, 7]    TCP poses [x y z qx qy qz qw] (left, right), world [m] (optional)
    q_start   [12]         optional: start configuration for that IK (default: home)
    gripper   [T, 2]       openness in [0, 1] (1 open, 0 closed), left, right
    objects/<name>/pose [T, 7]   world pose per step; attr shape = JSON shape dict
    held      [T, 2] int   index into the sorted object names, -1 for none (left, right)
    keyposes  [K] int      step indices of the keyposes
    rotri     [T, 21]      optional: a RoTri segment (ground truth or predicted)
    obs/...                optional observations (rgb, depth, segmentation per camera,
                           intrinsics, extrinsics, point clouds): any nested groups of
                           datasets, read only on request

Readers are an interface (:class:`EpisodeReader`): :func:`list_refs` turns paths into
small picklable :class:`EpisodeRef` handles (a directory of ``*.h5``/``*.hdf5`` files,
a single HDF5 file, or a JSON-lines file of ``rotri-proposal/1`` records), and
:func:`load` turns a handle into an :class:`Episode`. Loading is separate from listing so
that workers load episodes themselves and nothing holds more than one episode at a time.
Every failure to read is an :class:`~rotri_exec.exceptions.EpisodeFormatError` (or
another :class:`~rotri_exec.exceptions.InvalidInput`) naming the field.
"""

from __future__ import annotations

import json
import logging
import os
from abc import ABC, abstractmethod
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import h5py
import numpy as np

import robots
from rotri_exec.exceptions import EpisodeFormatError, FormatVersionError, InvalidInput
from rotri_exec.formats import loads, proposal_from_dict
from rotri_exec.types import NQ, Scene, SceneObject, Shape, as_array, as_gripper, as_poses

log = logging.getLogger(__name__)

EPISODE_FORMAT = "rotri-episode/1"
HDF5_SUFFIXES = (".h5", ".hdf5")
JSONL_SUFFIXES = (".jsonl", ".ndjson")


@dataclass(frozen=True)
class EpisodeObject:
    """A scene object of an episode: its shape and its world pose per step."""

    shape: Shape
    pose: np.ndarray  # [T, 7]


@dataclass(frozen=True)
class Episode:
    """One demonstration, rollout or policy proposal, validated on construction.

    Use :meth:`create`, which converts and checks every field. ``q`` or ``tcp`` (or
    both) must be given; all per-step arrays have the same length T.
    """

    gripper: np.ndarray  # [T, 2] openness (left, right)
    rate_hz: float  # [Hz] rate of the steps
    q: np.ndarray | None = None  # [T, 12] rad
    tcp: np.ndarray | None = None  # [T, 2, 7] world TCP poses
    q_start: np.ndarray | None = None  # [12] IK start where only tcp is given
    objects: dict[str, EpisodeObject] = field(default_factory=dict)  # sorted by name
    held: np.ndarray | None = None  # [T, 2] int, index into sorted object names, -1 none
    keyposes: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # [K] int
    rotri: np.ndarray | None = None  # [T, 21]
    robot: str = "dual_xarm6"
    task: str = ""
    instruction: str = ""
    seed: int | None = None
    success: bool | None = None
    object: str | None = None  # the manipulated object (for RoTri)
    scene: dict | None = None  # rotri-scene/1 dict placing the bases; None = default
    obs: dict | None = None  # nested dict of arrays (only when read with obs=True)
    name: str = ""  # where it came from (file stem, or "file.jsonl:LINE")
    recorded_objects: bool = True  # object poses were measured (False: a proposal's static scene)
    attached: dict[str, str] = field(default_factory=dict)  # {part: part it is fixed to} (Scene.attached)

    @classmethod
    def create(cls, *, gripper, rate_hz, q=None, tcp=None, q_start=None, objects=None, held=None,
               keyposes=None, rotri=None, robot="dual_xarm6", task="", instruction="", seed=None,
               success=None, object=None, scene=None, obs=None, name="", recorded_objects=True,
               attached=None) -> Episode:
        """Validate and build an episode. Raises InvalidInput (ShapeError, NonFiniteError...)."""
        if q is None and tcp is None:
            raise EpisodeFormatError("q", "an episode needs joint positions `q` or TCP poses `tcp`")
        qa = None if q is None else as_array(q, "q", (None, NQ))
        T = len(qa) if qa is not None else None
        ta = None
        if tcp is not None:
            ta = as_array(tcp, "tcp", (T, 2, 7))
            T = len(ta)
            ta = as_poses(ta.reshape(-1, 7), "tcp").reshape(T, 2, 7)
        if T == 0:
            raise EpisodeFormatError("q" if qa is not None else "tcp", "empty episode (need at least 1 step)")
        g = as_array(gripper, "gripper", (T, 2))
        as_gripper(g.reshape(-1), "gripper")
        try:
            rate = float(rate_hz)
        except (TypeError, ValueError):
            raise InvalidInput("rate_hz", f"expected a number, got {rate_hz!r}") from None
        if not (np.isfinite(rate) and rate > 0):
            raise InvalidInput("rate_hz", f"must be > 0. Got {rate_hz}")
        qs = None if q_start is None else as_array(q_start, "q_start", (NQ,))
        objs = {}
        for oname in sorted(objects or {}):
            o = objects[oname]
            shape = o.shape if isinstance(o, EpisodeObject) else o[0]
            pose = o.pose if isinstance(o, EpisodeObject) else o[1]
            if isinstance(shape, dict):
                shape = Shape.from_dict(shape, f"objects/{oname}.shape")
            objs[oname] = EpisodeObject(shape, as_poses(pose, f"objects/{oname}/pose", T))
        if held is None:
            h = np.full((T, 2), -1, dtype=np.int64)
        else:
            h = as_array(held, "held", (T, 2), dtype=np.int64)
            bad = (h < -1) | (h >= len(objs))
            if np.any(bad):
                step, arm = (int(i) for i in np.argwhere(bad)[0])
                raise InvalidInput(f"held[{step}, {arm}]", f"index must be -1 or in [0, {len(objs) - 1}] "
                                   f"(objects: {sorted(objs)}). Got {h[step, arm]}")
        kp = np.zeros(0, int) if keyposes is None else as_array(keyposes, "keyposes", (None,), dtype=np.int64)
        if len(kp) and (kp.min() < 0 or kp.max() >= T):
            raise InvalidInput("keyposes", f"indices must be in [0, {T - 1}]. Got {kp.tolist()}")
        r = None if rotri is None else as_array(rotri, "rotri", (T, 21))
        if object is not None and object not in objs:
            raise InvalidInput("object", f"unknown object {object!r}; valid: {', '.join(objs) or '(none)'}")
        att = dict(attached or {})
        for part, to in att.items():
            if part not in objs or to not in objs or part == to:
                raise InvalidInput(f"attached/{part}", f"must name two different objects of the episode "
                                   f"(objects: {', '.join(objs) or '(none)'}). Got {part!r} -> {to!r}")
        return cls(gripper=g, rate_hz=rate, q=qa, tcp=ta, q_start=qs, objects=objs, held=h, keyposes=kp,
                   rotri=r, robot=str(robot), task=str(task), instruction=str(instruction),
                   seed=None if seed is None else int(seed), success=None if success is None else bool(success),
                   object=object, scene=scene, obs=obs, name=name, recorded_objects=bool(recorded_objects),
                   attached=att)

    # ---- derived views ----------------------------------------------------------
    @property
    def T(self) -> int:
        return len(self.gripper)

    @property
    def dt(self) -> float:
        """Time between steps [s]."""
        return 1.0 / self.rate_hz

    @property
    def object_names(self) -> tuple[str, ...]:
        return tuple(self.objects)  # sorted on construction

    def held_names(self, step: int) -> dict[str, str | None]:
        """What each gripper holds at a step: {'left': name | None, 'right': name | None}."""
        names = self.object_names
        return {arm: (names[int(i)] if i >= 0 else None) for arm, i in zip(("left", "right"), self.held[step])}

    def scene_at(self, step: int = 0) -> Scene:
        """The scene (objects at their poses, held objects, attached parts) at a step."""
        objs = tuple(SceneObject(n, o.shape, o.pose[step]) for n, o in self.objects.items())
        return Scene(objs, self.held_names(step), dict(self.attached))


# ---- HDF5 writer / reader ---------------------------------------------------------
def _attr(value: Any) -> Any:
    """A Python value as an HDF5 attribute (None is stored by leaving the attribute out)."""
    if isinstance(value, (dict, list)):
        return json.dumps(value)
    return value


def _write_tree(group, tree: dict, compression: str | None) -> None:
    for key, value in tree.items():
        if isinstance(value, dict):
            _write_tree(group.require_group(key), value, compression)
        else:
            arr = np.asarray(value)
            comp = compression if arr.ndim > 0 and arr.size > 64 else None
            group.create_dataset(key, data=arr, compression=comp)


def write_episode(path: str | Path, episode: Episode, compression: str | None = "gzip") -> Path:
    """Write an episode as one ``rotri-episode/1`` HDF5 file (atomically: tmp + rename).

    Args:
        path: destination file (``.h5`` or ``.hdf5``).
        episode: a validated :class:`Episode`.
        compression: h5py compression of the larger datasets (None to disable).
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = EPISODE_FORMAT
        for key in ("robot", "task", "instruction", "rate_hz", "seed", "success", "object", "scene"):
            v = getattr(episode, key)
            if v is not None:
                f.attrs[key] = _attr(v)
        if episode.attached:  # optional: older readers ignore it
            f.attrs["attached"] = json.dumps(episode.attached, sort_keys=True)
        if episode.q is not None:
            f.create_dataset("q", data=episode.q, compression=compression)
        if episode.tcp is not None:
            f.create_dataset("tcp", data=episode.tcp, compression=compression)
        if episode.q_start is not None:
            f.create_dataset("q_start", data=episode.q_start)
        f.create_dataset("gripper", data=episode.gripper, compression=compression)
        og = f.create_group("objects")
        for name, o in episode.objects.items():
            g = og.create_group(name)
            g.attrs["shape"] = json.dumps(o.shape.to_dict())
            g.create_dataset("pose", data=o.pose, compression=compression)
        f.create_dataset("held", data=np.asarray(episode.held, dtype=np.int64))
        f.create_dataset("keyposes", data=np.asarray(episode.keyposes, dtype=np.int64))
        if episode.rotri is not None:
            f.create_dataset("rotri", data=episode.rotri, compression=compression)
        if episode.obs:
            _write_tree(f.create_group("obs"), episode.obs, compression)
    os.replace(tmp, path)
    return path


def _read_tree(group) -> dict:
    out = {}
    for key, item in group.items():
        out[key] = _read_tree(item) if isinstance(item, h5py.Group) else item[()]
    return out


def _decode(value: Any) -> Any:
    if isinstance(value, bytes):
        value = value.decode()
    if isinstance(value, np.generic):
        value = value.item()
    return value


def _json_attr(attrs: dict, key: str):
    """A JSON root attribute, parsed (None when absent)."""
    raw = attrs.get(key)
    if raw is None:
        return None
    try:
        return json.loads(raw)
    except ValueError as exc:
        raise EpisodeFormatError(key, f"not JSON: {exc}") from None


def _read_dataset(f, key: str, required: bool = False, names=None):
    """A dataset as numpy (``names``: the group's member names, listed once by the caller)."""
    if key not in (f if names is None else names):
        if required:
            raise EpisodeFormatError(key, "missing required dataset")
        return None
    try:
        return f[key][()]
    except Exception as exc:  # h5py raises OSError/KeyError/RuntimeError on damaged data
        raise EpisodeFormatError(key, f"cannot read dataset: {exc}") from None


def read_episode(path: str | Path, obs: bool = False) -> Episode:
    """Read and validate one ``rotri-episode/1`` HDF5 file.

    Args:
        path: the file.
        obs: also read the ``obs/`` group (large); off for audits.

    Raises:
        EpisodeFormatError: unreadable, truncated or not an episode; missing fields.
        FormatVersionError: another format or version.
        InvalidInput: a field with a wrong shape, NaN (``NonFiniteError``), bad values.
    """
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except Exception as exc:  # OSError for truncated / not HDF5
        raise EpisodeFormatError(str(path), f"cannot open as HDF5 (corrupt or truncated?): {exc}") from None
    with f:
        try:
            attrs = {k: _decode(v) for k, v in f.attrs.items()}
        except Exception as exc:
            raise EpisodeFormatError("attrs", f"cannot read root attributes: {exc}") from None
        fmt = attrs.get("format")
        if fmt != EPISODE_FORMAT:
            raise FormatVersionError("format", EPISODE_FORMAT, fmt)
        if "rate_hz" not in attrs:
            raise EpisodeFormatError("rate_hz", "missing required root attribute")
        names = set(f.keys())  # one listing instead of a lookup per optional field
        objects = {}
        if "objects" in names:
            for name, g in f["objects"].items():
                if "shape" not in g.attrs:
                    raise EpisodeFormatError(f"objects/{name}.shape", "missing shape attribute")
                try:
                    shape = json.loads(_decode(g.attrs["shape"]))
                except ValueError as exc:
                    raise EpisodeFormatError(f"objects/{name}.shape", f"not JSON: {exc}") from None
                pose = _read_dataset(g, "pose", required=True)
                objects[name] = (shape, pose)
        scene = _json_attr(attrs, "scene")
        success = attrs.get("success")
        attached = _json_attr(attrs, "attached")
        if attached is not None and not (isinstance(attached, dict)
                                         and all(isinstance(v, str) for v in attached.values())):
            raise EpisodeFormatError("attached", f"expected {{part: part}}, got {attached!r}")
        return Episode.create(
            gripper=_read_dataset(f, "gripper", True, names), rate_hz=attrs["rate_hz"],
            q=_read_dataset(f, "q", names=names), tcp=_read_dataset(f, "tcp", names=names),
            q_start=_read_dataset(f, "q_start", names=names), objects=objects,
            held=_read_dataset(f, "held", names=names), keyposes=_read_dataset(f, "keyposes", names=names),
            rotri=_read_dataset(f, "rotri", names=names), robot=attrs.get("robot", "dual_xarm6"),
            task=attrs.get("task", ""), instruction=attrs.get("instruction", ""), seed=attrs.get("seed"),
            success=None if success is None else bool(success), object=attrs.get("object"), scene=scene,
            obs=_read_tree(f["obs"]) if obs and "obs" in names else None, name=path.stem, attached=attached)


# ---- proposals as episodes --------------------------------------------------------
def episode_from_proposal(proposal, name: str = "", default_scene: Scene | None = None) -> Episode:
    """A ``rotri-proposal/1`` (:class:`~rotri_exec.types.Proposal`) as an episode.

    TCP targets become ``tcp``, the measured state ``q_start``, the scene's objects stand
    still at their poses (``recorded_objects=False``: not measurements), held objects stay
    held, ``dt`` gives the rate (default 20 Hz).
    """
    T = proposal.T
    scene = proposal.scene if proposal.scene is not None else (default_scene or Scene())
    names = sorted(scene.names)
    objects = {o.name: (o.shape, np.repeat(o.pose[None], T, 0)) for o in scene.objects}
    held = np.array([[names.index(scene.held[a]) if scene.held.get(a) else -1 for a in ("left", "right")]] * T)
    dt = proposal.dt if proposal.dt is not None else DEFAULT_PROPOSAL_DT
    return Episode.create(gripper=proposal.grippers(), rate_hz=1.0 / dt, tcp=proposal.targets(),
                          q_start=proposal.state.q, objects=objects, held=held,
                          keyposes=None if proposal.keyposes is None else proposal.keyposes.index,
                          rotri=proposal.rotri, robot=proposal.robot, object=proposal.object, name=name,
                          recorded_objects=False, attached=scene.attached)


DEFAULT_PROPOSAL_DT = 0.05  # [s] when a proposal gives no dt


# ---- the reader interface ---------------------------------------------------------
@dataclass(frozen=True, order=True)
class EpisodeRef:
    """A small, picklable handle to one episode in a source.

    Attributes:
        id: unique, stable id (relative file name, or ``file.jsonl:LINE``).
        path: the file.
        kind: the reader that loads it (``hdf5`` or ``proposal-jsonl``).
        offset: byte offset of the record (JSON lines), 0 otherwise.
        line: 1-based line number (JSON lines), 0 otherwise.
    """

    id: str
    path: str
    kind: str
    offset: int = 0
    line: int = 0


class EpisodeReader(ABC):
    """Lists the episodes of a path and loads one of them. Subclass to add converters."""

    kind: str = ""

    @abstractmethod
    def accepts(self, path: Path) -> bool:
        """Whether this reader handles the path."""

    @abstractmethod
    def refs(self, path: Path) -> Iterator[EpisodeRef]:
        """Handles of the episodes under a path, in a stable order (lazily)."""

    @abstractmethod
    def load(self, ref: EpisodeRef) -> Episode:
        """Read and validate one episode. Raises InvalidInput subclasses."""


class HDF5DirectoryReader(EpisodeReader):
    """A directory of ``*.h5`` / ``*.hdf5`` episode files (sorted, recursive), or one file."""

    kind = "hdf5"

    def accepts(self, path: Path) -> bool:
        return path.is_dir() or path.suffix.lower() in HDF5_SUFFIXES

    def refs(self, path: Path) -> Iterator[EpisodeRef]:
        if path.is_dir():
            files = sorted(p for p in path.rglob("*") if p.suffix.lower() in HDF5_SUFFIXES and p.is_file())
            for p in files:
                yield EpisodeRef(str(p.relative_to(path.parent)), str(p), self.kind)
        else:
            yield EpisodeRef(path.name, str(path), self.kind)

    def load(self, ref: EpisodeRef) -> Episode:
        ep = read_episode(ref.path)
        return _renamed(ep, ref.id)


class ProposalLinesReader(EpisodeReader):
    """A JSON-lines file, one ``rotri-proposal/1`` object per line (blank lines skipped)."""

    kind = "proposal-jsonl"

    def accepts(self, path: Path) -> bool:
        return path.is_file() and path.suffix.lower() in JSONL_SUFFIXES

    def refs(self, path: Path) -> Iterator[EpisodeRef]:
        offset = 0
        with open(path, "rb") as f:
            for lineno, raw in enumerate(f, 1):
                if raw.strip():
                    yield EpisodeRef(f"{path.name}:{lineno}", str(path), self.kind, offset, lineno)
                offset += len(raw)

    def load(self, ref: EpisodeRef) -> Episode:
        with open(ref.path, "rb") as f:
            f.seek(ref.offset)
            raw = f.readline()
        proposal = proposal_from_dict(loads(raw))
        return episode_from_proposal(proposal, name=ref.id, default_scene=_default_scene())


READERS: list[EpisodeReader] = [ProposalLinesReader(), HDF5DirectoryReader()]


def _reader(kind: str) -> EpisodeReader:
    for r in READERS:
        if r.kind == kind:
            return r
    raise InvalidInput("kind", f"no episode reader {kind!r}; valid: {', '.join(r.kind for r in READERS)}")


def list_refs(paths) -> Iterator[EpisodeRef]:
    """Episode handles of every path, in order. Raises InvalidInput for an unknown path.

    Ids start with each path's own name, so two paths with the same name (``a/data``,
    ``b/data``) would give clashing ids: that is refused.
    """
    seen: dict[str, Path] = {}
    for p in paths:
        path = Path(p)
        if not path.exists():
            raise InvalidInput("path", f"{path} does not exist")
        if path.name in seen and seen[path.name].resolve() != path.resolve():
            raise InvalidInput("path", f"{seen[path.name]} and {path} have the same name; their episode "
                               f"ids would clash (rename or link one of them)")
        seen[path.name] = path
        for r in READERS:
            if r.accepts(path):
                yield from r.refs(path)
                break
        else:
            raise InvalidInput("path", f"{path}: not a directory, an HDF5 file ({', '.join(HDF5_SUFFIXES)}) "
                               f"or a JSON-lines proposal file ({', '.join(JSONL_SUFFIXES)})")


def load(ref: EpisodeRef) -> Episode:
    """Load the episode a handle points at (with the reader of its kind)."""
    return _reader(ref.kind).load(ref)


def iter_episodes(paths) -> Iterator[Episode]:
    """Every episode of the paths, one at a time (raises on the first unreadable one)."""
    for ref in list_refs(paths):
        yield load(ref)


def _renamed(ep: Episode, name: str) -> Episode:
    return replace(ep, name=name)


_DEFAULT_SCENE: Scene | None = None


def _default_scene() -> Scene:
    """The objects of the robot's default scene file (for proposals without a scene)."""
    global _DEFAULT_SCENE
    if _DEFAULT_SCENE is None:
        data = robots.load("dual_xarm6").scene or {}
        _DEFAULT_SCENE = Scene.from_dict({"objects": data.get("objects", [])}, "default scene")
    return _DEFAULT_SCENE


__all__ = [
    "EPISODE_FORMAT",
    "READERS",
    "Episode",
    "EpisodeObject",
    "EpisodeReader",
    "EpisodeRef",
    "HDF5DirectoryReader",
    "ProposalLinesReader",
    "episode_from_proposal",
    "iter_episodes",
    "list_refs",
    "load",
    "read_episode",
    "write_episode",
]
