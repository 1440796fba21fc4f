"""Turn a parsed :class:`~tamp.core.scene.Scene` into the planners' runtime objects.

A :class:`World` owns the robot, the gripper, the collision scene (table + obstacles), the
object models and, per object, a :class:`~midlevel.regrasp.RegraspSolver` whose grasps and
placements come through the persistent result cache.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace

import numpy as np

from lowlevel.collision import CollisionScene
from lowlevel.errors import InputError
from lowlevel.robot import Robot
from lowlevel.robot_obstacles import add_robot_bodies
from midlevel.cache import ResultCache, cached_plan_grasps, cached_plan_placements
from midlevel.dual_regrasp import dual_handovers
from midlevel.fixtures import load_fixture
from midlevel.grasps import GraspParams
from midlevel.gripper import Gripper
from midlevel.handover import HandoverNode
from midlevel.objects import ObjectModel, load_object
from midlevel.placements import PlacementParams, object_radius
from midlevel.regions import GraspRegion, catalogue_grasp_region
from midlevel.regrasp import RegraspParams, RegraspSolver
from midlevel.stability import required_margin
from tamp.core.goal_support import goal_support
from tamp.core.robot_setup import RobotSetup, build_robots
from tamp.core.scene import Scene

__all__ = ["World", "build_world"]


@dataclass
class World:
    """Runtime objects of a scene.

    Attributes:
        scene: the parsed scene file.
        robot: the :class:`~lowlevel.robot.Robot` at its base pose.
        gripper: the hand model used for grasp planning.
        collision: the static world: the table half-space ``"table"`` and the obstacles.
        objects: object name -> :class:`~midlevel.objects.ObjectModel`.
        obstacle_models: obstacle name -> its mesh model (for pictures and validation).
        robot_setup: how the robot was configured (home, self-collision pairs; reported).
        arms: every arm of the scene by name (``robot`` is the first one's), each with its
            gripper and how it was configured.
    """

    scene: Scene
    robot: Robot
    gripper: Gripper
    collision: CollisionScene
    objects: dict[str, ObjectModel]
    obstacle_models: dict[str, ObjectModel]
    cache_dir: str | os.PathLike | None = None
    use_cache: bool = True
    cache_hits: dict[str, bool] = field(default_factory=dict)
    timings: dict[str, dict[str, float]] = field(default_factory=dict)
    _solvers: dict[str, RegraspSolver] = field(default_factory=dict)
    _handovers: dict[str, list[HandoverNode]] = field(default_factory=dict)
    robot_setup: RobotSetup | None = None
    arms: dict[str, RobotSetup] = field(default_factory=dict)

    @property
    def placement_params(self) -> PlacementParams:
        """The placement planner's parameters of the scene's ``[planner]`` section."""
        return PlacementParams(min_margin=self.scene.planner.min_margin)

    def min_margin(self, name: str) -> float:
        """Metres the centre of mass of object ``name`` must project inside its support
        polygon: the placement planner's minimum, which the start and goal checks require
        and the plan states for the validator's release check."""
        obj = self.objects[name]
        radius = object_radius(obj.vertices, obj.center_of_mass)
        return self.placement_params.min_margin_for(radius)

    def release_margin(self, name: str) -> float:
        """Metres the plan states for the releases of object ``name`` (``stability_margin``,
        the validator's release check): the margin its releases were chosen with. Every
        placement the regrasp solver releases on, and the goal, holds by the tipping angle
        (:attr:`~midlevel.placements.PlacementParams.min_tip_angle`), so each has at least
        ``com_height * tan(min_tip_angle)``: the smallest of those over the placements that
        hold and the released goal, never below :meth:`min_margin`."""
        floor = self.min_margin(name)
        heights = []
        if name in self._solvers:
            heights += [p.com_height for p in self._solvers[name].placements if p.holds]
        spec = self.scene.objects[name]
        if spec.T_world_goal is not None and spec.goal_kind != "hold":
            heights.append(goal_support(name, self.scene, self).com_height)
        heights = [h for h in heights if np.isfinite(h)]
        if not heights:
            return floor
        angle = self.placement_params.min_tip_angle
        return max(floor, float(required_margin(min(heights), angle)))

    def arm_scene(self, arm: str) -> CollisionScene:
        """The static world as arm ``arm`` sees it: the table, the obstacles and every other
        arm at its home (jaws open), its bodies named ``ARM/LINK``."""
        scene = self.collision.copy()
        for other, setup in self.arms.items():
            if other != arm:
                r = setup.robot
                add_robot_bodies(scene, r, r.q_home, float(r.width_limits[1]), other)
        return scene

    def solver(self, name: str, arm: str | None = None) -> RegraspSolver:
        """The regrasp solver of object ``name`` (grasps and placements planned or cached);
        with ``arm`` (a scene of several arms), that arm's, with its gripper and robot, the
        other arms at their homes in its world (:meth:`arm_scene`)."""
        key = name if arm is None else f"{name}@{arm}"
        if key not in self._solvers:
            self._solvers[key] = self._make_solver(name, arm)
        return self._solvers[key]

    def _make_solver(self, name: str, arm: str | None) -> RegraspSolver:
        if arm is not None and arm not in self.arms:
            known = ", ".join(self.arms) or "none"
            raise InputError(f"the scene has no arm {arm!r} (arms: {known})")
        robot = self.robot if arm is None else self.arms[arm].robot
        gripper = self.gripper if arm is None else self.arms[arm].gripper
        collision = self.collision if arm is None else self.arm_scene(arm)
        obj = self.objects[name]
        p = self.scene.planner
        t0 = time.perf_counter()
        grasps, hit_g = cached_plan_grasps(
            obj, gripper, GraspParams(mu=p.mu, seed=p.seed), self.cache_dir, self.use_cache
        )
        t1 = time.perf_counter()
        placements, hit_p = cached_plan_placements(
            obj,
            grasps,
            gripper,
            None,
            self.placement_params,
            self.cache_dir,
            self.use_cache,
        )
        t2 = time.perf_counter()
        self.cache_hits[name] = hit_g and hit_p
        self.timings[name] = {"grasps_s": t1 - t0, "placements_s": t2 - t1}
        spots = list(self.scene.regrasp)
        spec = self.scene.object(name)
        region = None
        if spec.grasp_region is not None and spec.grasp_region_everywhere:
            region = GraspRegion(*spec.grasp_region)
        return RegraspSolver(
            obj,
            gripper,
            robot,
            grasps,
            placements,
            collision,
            spots,
            RegraspParams(omega=p.omega, robust_weight=p.robust_grasp_weight),
            cache=ResultCache(self.cache_dir) if self.use_cache else None,
            region=region,
        )

    def handovers(self, name: str) -> list[HandoverNode]:
        """The handover nodes of object ``name`` between every pair of arms (the scene's
        ``handover_poses`` per pair, sampled with its ``seed``; computed once per object: they
        depend on the arms and the static world, not on the query)."""
        key = f"{name}@handovers"
        if key not in self._handovers:
            p = self.scene.planner
            solvers = {arm: self.solver(name, arm) for arm in self.arms}
            self._handovers[key] = dual_handovers(solvers, p.handover_poses, p.seed)
        return self._handovers[key]

    def goal_region(self, name: str) -> GraspRegion | None:
        """The :class:`~midlevel.regions.GraspRegion` the grasp at object ``name``'s goal must
        lie in: the scene's ``grasp_region``, else for a held goal the catalogue's functional
        region of its mesh (the drill's handle), else None (any grasp)."""
        spec = self.scene.object(name)
        if spec.grasp_region is not None:
            return GraspRegion(*spec.grasp_region)
        source = self.objects[name].source
        if spec.hold and source.startswith("catalogue:"):
            return catalogue_grasp_region(source.removeprefix("catalogue:"))
        return None

    def object_scene(self, T_world: dict[str, np.ndarray]) -> CollisionScene:
        """A scene of objects (name -> pose ``(4, 4)``), e.g. those already placed."""
        out = CollisionScene()
        for name, T in T_world.items():
            obj = self.objects[name]
            out.add_mesh(name, obj.vertices, obj.faces, T)
        return out


def build_world(
    scene: Scene, cache_dir: str | os.PathLike | None = None, use_cache: bool = True
) -> World:
    """Load the robot, gripper, obstacles and objects named by ``scene``."""
    arms = build_robots(scene.robots, cache_dir=cache_dir, use_cache=use_cache)
    setup = arms[scene.robot.arm]
    collision = CollisionScene()
    collision.add_halfspace("table")
    obstacle_models: dict[str, ObjectModel] = {}
    for o in scene.obstacles:
        model = load_fixture(o.mesh, o.scale)
        obstacle_models[o.name] = model
        collision.add_mesh(o.name, model.vertices, model.faces, o.T_world_obstacle)
    objects = {name: load_object(o.mesh, scale=o.scale) for name, o in scene.objects.items()}
    for name, obj in objects.items():
        objects[name] = replace(obj, name=name)
    return World(
        scene,
        setup.robot,
        setup.gripper,
        collision,
        objects,
        obstacle_models,
        cache_dir,
        use_cache,
        robot_setup=setup,
        arms=arms,
    )
