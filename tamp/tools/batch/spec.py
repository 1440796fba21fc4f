"""Batch specs: a family of generated tasks, read from TOML and expanded into :class:`BatchTask`.

A spec names a template scene (the robot, the planner settings, the obstacles and the regrasp
spots), the objects, where they start (random resting poses in a box on the table), their
goals (the template's own objects' goals, or table slots), and the robots, grippers and motion
seeds to solve every draw with::

    version = 1                          # the spec format version (required)
    name = "packing-sweep"               # names the tasks
    draws = 4                            # scene draws ...
    seed = 0                             # ... each from numpy's generator seeded [seed, draw]
    robots = ["panda"]                   # every draw is solved with every robot,
    grippers = ["panda"]                 # every gripper ("template": the template scene's
                                         # own, e.g. an arm given by its URDF)
    motion_seeds = [0]                   # and every motion-planner seed
    max_rounds = 20                      # task-planning calls per task

    [template]
    scene = "../../domains/packing/scene.toml"   # relative to the spec file

    [objects]
    per_task = 1                         # objects moved in each task
    template = ["item_1", "item_2"]      # EITHER objects of the template (their mesh and goal)
    # meshes = ["puzzle_l", "parts/bracket.stl"]   # OR catalogue names / mesh files ...
    # folder = "parts"                   # ... or every mesh file of a folder,
    # scale = 1.0                        # scaled uniformly, with goals at the [[slots]]

    [start]                              # start positions: uniform in this box (m), at a
    lower = [0.30, -0.36]                # random stable placement and a uniform yaw
    upper = [0.66, -0.06]

    # [[slots]]                          # goals of meshes/folder objects: object k goes to a
    # xy = [0.45, 0.30]                  # distinct random slot, resting there on a random
    # yaw = 0.0                          # stable placement (yaw optional: random)

Expansion is deterministic: the same spec gives the same tasks, the same scenes and the same
task ids (a hash of the task's files, robot, gripper and seeds); another ``seed`` gives other
start poses. A task is a packing problem (:func:`tamp.tools.taskgen.packing_problem`). Template
meshes and obstacles must be catalogue names or absolute paths (the scene text is copied).
"""

from __future__ import annotations

import hashlib
import os
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, ValidationError, model_validator
from pydantic_core import PydanticCustomError

from lowlevel.collision import mesh_geometry
from lowlevel.errors import InputError
from midlevel.catalogue import CATALOGUE
from midlevel.objects import load_object
from midlevel.placements import PlacementParams, stable_placements
from midlevel.resting_poses import placement_at
from tamp.core.pddl import DOMAINS_DIR
from tamp.core.scene import load_scene
from tamp.core.world import build_world
from tamp.formats import MESH_SUFFIXES, StrictModel, format_validation_error, is_mesh_file
from tamp.formats.common import Name, Number, Vec2
from tamp.tools.taskgen import (
    draw_start,
    edit_scene,
    object_entry,
    packing_problem,
    start_overlaps,
    variant_scene,
)

__all__ = [
    "SPEC_VERSION",
    "MAX_DRAWS",
    "TEMPLATE",
    "BatchSpec",
    "BatchTask",
    "load_spec",
    "parse_spec",
    "expand_spec",
    "mesh_list",
]

#: The batch spec version this code reads (``version = 1``).
SPEC_VERSION = 1
#: Start poses drawn per object before a draw is given up (overlaps with obstacles or other
#: objects are drawn again).
MAX_DRAWS = 50

PositiveInt = Annotated[int, Field(gt=0)]


class TemplateSection(StrictModel):
    """The template scene."""

    scene: Name = Field(description="scene TOML file, relative to the spec file")


class ObjectsSection(StrictModel):
    """Which objects each task moves."""

    per_task: PositiveInt = Field(1, description="objects moved in each task")
    template: list[Name] | None = Field(
        None, description="names of template objects (their mesh and goal are kept)"
    )
    meshes: list[Name] | None = Field(None, description="catalogue names or mesh files")
    folder: Name | None = Field(None, description="every mesh file of this folder")
    scale: Annotated[float, Field(gt=0, allow_inf_nan=False)] = Field(
        1.0, description="uniform scale of meshes/folder objects"
    )

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in ("template", "meshes", "folder") if getattr(self, k) is not None]
        if len(given) != 1:
            raise PydanticCustomError(
                "objects_source",
                "give exactly one of template, meshes or folder (got {got})",
                {"got": ", ".join(given) or "none"},
            )
        if self.template is not None and self.per_task > len(self.template):
            raise PydanticCustomError(
                "per_task",
                "per_task {n} is more than the {m} template objects",
                {"n": self.per_task, "m": len(self.template)},
            )
        return self


class StartSection(StrictModel):
    """The box of start positions on the table, metres."""

    lower: Vec2
    upper: Vec2

    @model_validator(mode="after")
    def _ordered(self):
        if any(lo > hi for lo, hi in zip(self.lower, self.upper, strict=True)):
            raise PydanticCustomError("box", "lower must not exceed upper", {})
        return self


class SlotEntry(StrictModel):
    """A goal slot on the table: the object's centre of mass above ``xy`` (m) at ``yaw``
    (rad; absent: random)."""

    xy: Vec2
    yaw: Number | None = None


#: The robot or gripper name that keeps the template scene's own (an arm by its URDF).
TEMPLATE = "template"


class BatchSpec(StrictModel):
    """A batch spec file (TOML)."""

    version: int = Field(description=f"spec format version ({SPEC_VERSION})")
    name: Name = "batch"
    draws: PositiveInt = Field(description="scene draws")
    seed: int = 0
    robots: list[Name] = ["panda"]
    grippers: list[Name] = ["panda"]
    motion_seeds: list[int] = [0]
    max_rounds: PositiveInt = 20
    template: TemplateSection
    objects: ObjectsSection
    start: StartSection
    slots: list[SlotEntry] = []

    @model_validator(mode="before")
    @classmethod
    def _version(cls, data: Any) -> Any:
        if isinstance(data, dict) and "version" in data and data["version"] != SPEC_VERSION:
            raise PydanticCustomError(
                "version",
                "{text}",
                {"text": f"unknown batch spec version {data['version']!r} (this code reads "
                 f"{SPEC_VERSION})"},
            )  # fmt: skip
        return data

    @model_validator(mode="after")
    def _slots(self):
        for key in ("robots", "grippers", "motion_seeds"):
            if not getattr(self, key):
                raise PydanticCustomError("empty", "{key}: give at least one", {"key": key})
        if self.objects.template is None and len(self.slots) < self.objects.per_task:
            raise PydanticCustomError(
                "slots",
                "meshes/folder objects need at least per_task = {n} [[slots]], got {m}",
                {"n": self.objects.per_task, "m": len(self.slots)},
            )
        return self


@dataclass(frozen=True)
class BatchTask:
    """One generated task, with everything a worker needs (no file of the driver's disk except
    mesh files named by absolute path).

    Attributes:
        id: stable id: 16 hex digits of the sha256 of the three files, robot, gripper, seed
            and ``max_rounds``.
        name: readable name ``<spec name>-<draw>-<robot>-<gripper>-s<seed>``.
        draw: the scene draw this task comes from.
        domain_pddl, problem_pddl, scene_toml: the task's files.
        robot, gripper: names.
        seed: the motion planner's seed.
        max_rounds: task-planning calls allowed.
        objects: the moved objects' names, in order.
        meshes: their meshes (catalogue names or file paths), in the same order.
    """

    id: str
    name: str
    draw: int
    domain_pddl: str
    problem_pddl: str
    scene_toml: str
    robot: str
    gripper: str
    seed: int
    max_rounds: int
    objects: tuple[str, ...]
    meshes: tuple[str, ...]

    def write(self, folder: str | os.PathLike) -> Path:
        """Write ``domain.pddl``, ``problem.pddl`` and ``scene.toml`` into ``folder``."""
        out = Path(folder)
        out.mkdir(parents=True, exist_ok=True)
        for file, text in (
            ("domain.pddl", self.domain_pddl),
            ("problem.pddl", self.problem_pddl),
            ("scene.toml", self.scene_toml),
        ):
            (out / file).write_text(text)
        return out


def parse_spec(data: object, label: str = "spec") -> BatchSpec:
    """Validate parsed TOML ``data`` as a batch spec.

    Raises:
        InputError: one line naming ``label``, the key path and the problem.
    """
    try:
        return BatchSpec.model_validate(data)
    except ValidationError as exc:
        raise InputError(format_validation_error(exc, label, "toml")) from None


def load_spec(path: str | os.PathLike) -> BatchSpec:
    """Read and validate a spec file (see the module docstring).

    Raises:
        InputError: the file is missing, is not TOML, or does not follow the format.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"batch spec not found: {p}")
    try:
        data = tomllib.loads(p.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{p.name}: not valid TOML: {exc}") from None
    return parse_spec(data, p.name)


def mesh_list(spec: BatchSpec, base: str | os.PathLike) -> list[str]:
    """The meshes of a ``meshes``/``folder`` spec: catalogue names and absolute file paths
    (relative ones resolved against ``base``, the spec's folder).

    Raises:
        InputError: a missing file or folder, a name that is neither.
    """
    base = Path(base)

    objects = spec.objects
    if objects.folder is not None:
        folder = (base / objects.folder).resolve()
        if not folder.is_dir():
            raise InputError(f"objects.folder: no such folder: {folder}")
        found = sorted(str(f) for f in folder.iterdir() if f.suffix.lower() in MESH_SUFFIXES)
        if not found:
            raise InputError(
                f"objects.folder: no mesh file ({', '.join(MESH_SUFFIXES)}) in {folder}"
            )
        return found
    out = []
    for m in objects.meshes or ():
        if is_mesh_file(m):
            path = (base / m).resolve()
            if not path.is_file():
                raise InputError(f"objects.meshes: mesh file not found: {path}")
            out.append(str(path))
        elif m in CATALOGUE:
            out.append(m)
        else:
            raise InputError(
                f"objects.meshes: {m!r} is neither a catalogue object ({', '.join(CATALOGUE)}) "
                "nor a mesh file"
            )
    return out


def _task_id(*parts: object) -> str:
    h = hashlib.sha256()
    for p in parts:
        h.update(str(p).encode())
        h.update(b"\0")
    return h.hexdigest()[:16]


def expand_spec(spec: BatchSpec, base_dir: str | os.PathLike = ".") -> list[BatchTask]:
    """The tasks of ``spec``: for every draw ``0..draws-1`` (numpy generator seeded
    ``[seed, draw]``), every robot, every gripper and every motion seed, in that order.

    Args:
        spec: a parsed spec.
        base_dir: the folder relative paths of the spec are resolved against (the spec
            file's folder).

    Raises:
        InputError: a missing template or mesh, a template object that does not exist, or a
            draw whose starts keep overlapping (:data:`MAX_DRAWS` tries per object).
    """
    template = _load_template(spec, Path(base_dir))
    models = _Models(template.params)
    tasks: list[BatchTask] = []
    for draw in range(spec.draws):
        rng = np.random.default_rng([spec.seed, draw])
        picks = rng.choice(
            len(template.pool), size=spec.objects.per_task, replace=spec.objects.template is None
        )
        if spec.objects.template is not None:
            drawn = _draw_template_objects(spec, template, models, rng, picks, draw)
        else:
            drawn = _draw_mesh_objects(spec, template, models, rng, picks, draw)
        tasks += _draw_tasks(spec, template, draw, drawn)
    return tasks


@dataclass(frozen=True, eq=False)
class _Template:
    """The spec's template scene: its file, text, parsed scene and world, the packing domain,
    the placement parameters and the pool the objects are drawn from (template object names
    or mesh references)."""

    path: Path
    text: str
    scene: Any
    world: Any
    domain: str
    params: Any
    pool: list[str]


def _load_template(spec: BatchSpec, base: Path) -> _Template:
    """The :class:`_Template` of ``spec`` (relative paths against ``base``)."""
    template_path = (base / spec.template.scene).resolve()
    if not template_path.is_file():
        raise InputError(f"template.scene: scene file not found: {template_path}")
    template_text = template_path.read_text()
    scene = load_scene(template_path)
    world = build_world(scene, use_cache=False)
    domain = (DOMAINS_DIR / "packing" / "domain.pddl").read_text()
    params = PlacementParams(min_margin=scene.planner.min_margin)
    objects = spec.objects
    pool: list[str]
    if objects.template is not None:
        unknown = [n for n in objects.template if n not in scene.objects]
        if unknown:
            raise InputError(
                f"objects.template: {', '.join(unknown)} not in {template_path.name} "
                f"(its objects: {', '.join(scene.objects) or 'none'})"
            )
        pool = list(objects.template)
    else:
        pool = mesh_list(spec, base)
    return _Template(template_path, template_text, scene, world, domain, params, pool)


class _Models:
    """The objects of one expansion, loaded once per mesh key: the model, its stable
    placements and its collision geometry."""

    def __init__(self, params) -> None:
        self.params = params
        self._models: dict[str, tuple] = {}

    def get(self, key: str, mesh: str, scale: float) -> tuple:
        """``(model, placements, geometry)`` of ``mesh`` at ``scale``, stored under ``key``."""
        if key not in self._models:
            obj = load_object(mesh, scale=scale)
            self._models[key] = (
                obj,
                stable_placements(obj, self.params),
                mesh_geometry(obj.vertices, obj.faces),
            )
        return self._models[key]


@dataclass(frozen=True)
class _Drawn:
    """The objects of one draw: names, mesh references, start poses of template objects
    (moved by :func:`~tamp.tools.taskgen.variant_scene`) and scene entries of new objects."""

    names: list[str]
    meshes: list[str]
    starts: dict
    extra: list[str]


def _draw_template_objects(spec: BatchSpec, t: _Template, models: _Models, rng, picks, draw):
    """The template objects ``picks`` (indices into the pool), in the template's order, each
    at a fresh start pose."""
    placed: dict[str, tuple] = {}
    starts: dict = {}
    names: list[str] = []
    meshes: list[str] = []
    chosen = [t.pool[int(i)] for i in picks]
    order = [n for n in t.scene.objects if n in chosen]  # the template's order
    for name in order:
        o = t.scene.objects[name]
        obj, pls, geom = models.get(f"{name}", o.mesh, o.scale)
        starts[name] = _free_start(rng, pls, obj, geom, spec, t.world, placed, draw, name)
        placed[name] = (geom, starts[name])
        names.append(name)
        meshes.append(o.mesh)
    return _Drawn(names, meshes, starts, [])


def _draw_mesh_objects(spec: BatchSpec, t: _Template, models: _Models, rng, picks, draw):
    """New objects of the meshes ``picks`` (indices into the pool), each at a fresh start
    pose, with its goal at a random slot in a random stable placement."""
    objects = spec.objects
    placed: dict[str, tuple] = {}
    names: list[str] = []
    meshes: list[str] = []
    extra: list[str] = []
    slots = rng.permutation(len(spec.slots))[: objects.per_task]
    for j, (i, s) in enumerate(zip(picks, slots, strict=True)):
        name = f"obj_{j + 1}"
        mesh = t.pool[int(i)]
        obj, pls, geom = models.get(mesh, mesh, objects.scale)
        T_start = _free_start(rng, pls, obj, geom, spec, t.world, placed, draw, name)
        placed[name] = (geom, T_start)
        slot = spec.slots[int(s)]
        yaw = float(rng.uniform(-np.pi, np.pi)) if slot.yaw is None else slot.yaw
        pl = pls[int(rng.integers(len(pls)))]
        T_goal = placement_at(pl, tuple(slot.xy), yaw, obj.center_of_mass)
        extra.append(object_entry(name, mesh, T_start, T_goal, scale=objects.scale))
        names.append(name)
        meshes.append(mesh)
    return _Drawn(names, meshes, {}, extra)


def _draw_tasks(spec: BatchSpec, t: _Template, draw: int, drawn: _Drawn) -> list[BatchTask]:
    """The tasks of one draw: its scene for every robot and gripper, with every motion seed."""
    names = drawn.names
    keep = names if spec.objects.template is not None else []
    problem = packing_problem(names, f"{spec.name}-{draw}")
    tasks: list[BatchTask] = []
    for robot in spec.robots:
        for gripper in spec.grippers:
            text = edit_scene(
                t.text,
                keep=keep,
                robot=None if robot == TEMPLATE else robot,
                gripper=None if gripper == TEMPLATE else gripper,
                extra=drawn.extra,
            )
            if drawn.starts:
                text = variant_scene(text, drawn.starts)
            header = f"# Generated by tamp batch: {spec.name}, draw {draw}, {robot} + {gripper}.\n"
            text = header + text
            for seed in spec.motion_seeds:
                tid = _task_id(t.domain, problem, text, robot, gripper, seed, spec.max_rounds)
                tasks.append(
                    BatchTask(
                        id=tid,
                        name=f"{spec.name}-{draw:04d}-{robot}-{gripper}-s{seed}",
                        draw=draw,
                        domain_pddl=t.domain,
                        problem_pddl=problem,
                        scene_toml=text,
                        robot=robot,
                        gripper=gripper,
                        seed=seed,
                        max_rounds=spec.max_rounds,
                        objects=tuple(names),
                        meshes=tuple(drawn.meshes),
                    )
                )
    return tasks


def _free_start(rng, placements, obj, geom, spec: BatchSpec, world, placed, draw: int, name: str):
    """A start pose of ``obj`` in the spec's start box clear of the obstacles and of the
    objects ``placed`` so far."""
    if not placements:
        raise InputError(f"draw {draw}: {name} ({obj.source}) has no stable placement")
    for _ in range(MAX_DRAWS):
        T = draw_start(rng, placements, obj.center_of_mass, spec.start.lower, spec.start.upper)
        if not start_overlaps(world.collision, geom, T, placed):
            return T
    raise InputError(
        f"draw {draw}: no start of {name} clear of the obstacles and the other objects in "
        f"{MAX_DRAWS} tries (enlarge [start] or move it away from the obstacles)"
    )
