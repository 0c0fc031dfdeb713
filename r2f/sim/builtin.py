"""The built-in CPU simulator: ProcTHOR-schema scenes, ray-cast frames, grid navigation.

``BuiltinSimulator`` implements :class:`r2f.sim.base.Simulator`. Scenes are
named by an episode's ``scene_id`` (``<houses file>#<index>``, resolved
against ``scenes_dir``) or set directly with :meth:`BuiltinSimulator.set_scene`.
Built scenes (mesh, renderer, navigable grid) are cached per scene id.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import os
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.geometry import camera_pose, heading_vector, quaternion_to_yaw, wrap_angle
from r2f.scene.model import Scene
from r2f.scene.procthor import load_scene
from r2f.sim.base import AgentState
from r2f.sim.config import SimConfig
from r2f.sim.navigation import NavGrid
from r2f.sim.renderer import Renderer
from r2f.types import Action, CameraIntrinsics, Episode, Observation

log = logging.getLogger(__name__)

SceneLoader = Callable[[str], Scene]
"""Turns a resolved scene ref into a :class:`Scene`."""


@dataclass
class _Loaded:
    scene: Scene
    renderer: Renderer
    navgrid: NavGrid
    planning_grids: dict[float, NavGrid] = field(default_factory=dict)


class BuiltinSimulator:
    """A posed RGB-D-semantic world on the CPU (see :mod:`r2f.types` for conventions).

    Args:
        config: simulator configuration (``SimConfig.preset(...)`` for presets).
        scenes_dir: folder that relative ``scene_id`` paths are resolved against.
        scene_loader: custom ``ref -> Scene`` loader (default: the ProcTHOR loader).
        cache_size: how many built scenes to keep.
    """

    def __init__(
        self,
        config: SimConfig | None = None,
        scenes_dir: str | os.PathLike[str] | None = None,
        scene_loader: SceneLoader | None = None,
        cache_size: int = 4,
    ) -> None:
        self.config = config or SimConfig()
        self.scenes_dir = Path(scenes_dir) if scenes_dir is not None else None
        self._loader: SceneLoader = scene_loader or (lambda ref: load_scene(ref, config=self.config.scene))
        self._cache: OrderedDict[str, _Loaded] = OrderedDict()
        self._cache_size = max(int(cache_size), 1)
        self._cur: _Loaded | None = None
        self._intrinsics = CameraIntrinsics.from_hfov(
            self.config.render.width, self.config.render.height, self.config.render.hfov_deg
        )
        self._pos = np.zeros(3)
        self._yaw = 0.0
        self._step = 0
        self.collisions = 0
        """Number of ``move_forward`` actions blocked (fully or partly) since the last reset."""
        self.path_length = 0.0
        """Planar distance (m) the agent has travelled since the last reset."""
        self.start_snap_distance = 0.0
        """How far (m) the last start position had to be moved to become navigable."""
        self.last_collided = False
        """Whether the last action was a blocked ``move_forward``."""

    # ----------------------------------------------------------------- scenes

    def resolve_scene_ref(self, scene_id: str) -> str:
        """The scene ref with a relative path resolved against ``scenes_dir``."""
        path, sep, index = scene_id.rpartition("#") if "#" in scene_id else (scene_id, "", "")
        p = Path(path)
        if self.scenes_dir is not None and not p.is_absolute():
            p = self.scenes_dir / p
        return f"{p}{sep}{index}"

    def _build(self, scene: Scene) -> _Loaded:
        return _Loaded(scene, Renderer(scene, self.config.render), NavGrid(scene, self.config.nav))

    def load(self, scene_id: str) -> Scene:
        """Load (or fetch from the cache) and activate the scene named ``scene_id``."""
        key = self.resolve_scene_ref(scene_id)
        hit = self._cache.get(key)
        if hit is None:
            hit = self._build(self._loader(key))
            self._cache[key] = hit
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        else:
            self._cache.move_to_end(key)
        self._cur = hit
        return hit.scene

    def set_scene(
        self, scene: Scene, position: ArrayLike | None = None, yaw: float | None = None
    ) -> Observation:
        """Activate a scene object directly and place the agent (default: the scene's start pose,
        else the most open navigable point). Returns the first frame."""
        self._cur = self._build(scene)
        if position is None:
            position = scene.start_position if scene.start_position is not None else self._open_point()
        if yaw is None:
            yaw = scene.start_yaw if scene.start_yaw is not None else 0.0
        return self._place(position, yaw)

    def _open_point(self) -> NDArray[np.float64]:
        g = self.navgrid
        cells = np.argwhere(g.components == g.largest_component)
        if len(cells) == 0:
            raise ValueError(f"scene {self.scene.name}: no navigable floor to place the agent on")
        k = int(np.argmax(g.clearance[cells[:, 0], cells[:, 1]]))
        return g.cell_to_world(cells[k : k + 1])[0]

    def _require(self) -> _Loaded:
        if self._cur is None:
            raise RuntimeError("no scene loaded: call reset(episode) or set_scene(scene) first")
        return self._cur

    @property
    def scene(self) -> Scene:
        return self._require().scene

    def category_of(self, semantic_id: int) -> str | None:
        """Ground-truth category of a semantic id in the current scene (None for -1 / unknown):
        what the ``label`` perception mode reads; a real robot has no such thing."""
        return self.scene.category_of(semantic_id)

    def room_type_of(self, semantic_id: int) -> str | None:
        """Ground-truth room type of a structure id (floor, ceiling, wall copy) in the current scene,
        ``None`` for objects and -1: what the ``label`` mode with room context reads."""
        return self.scene.room_type_of(semantic_id)

    @property
    def navgrid(self) -> NavGrid:
        return self._require().navgrid

    def planning_navgrid(self, extra_clearance: float) -> NavGrid:
        """A navigable grid of the current scene for a body ``extra_clearance`` m wider (cached).

        Like recomputing Habitat's navmesh with a larger agent radius: a planner that keeps this
        margin never sends a discrete-action agent through a passage only as wide as its body.
        """
        hit = self._require()
        key = round(float(extra_clearance), 4)
        grid = hit.planning_grids.get(key)
        if grid is None:
            nav = dataclasses.replace(self.config.nav, agent_radius=self.config.nav.agent_radius + key)
            grid = NavGrid(hit.scene, nav)
            hit.planning_grids[key] = grid
        return grid

    @property
    def renderer(self) -> Renderer:
        return self._require().renderer

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intrinsics

    # ----------------------------------------------------------------- episode

    def reset(self, episode: Episode) -> Observation:
        """Load the episode's scene, place the agent at its start; first frame."""
        self.load(episode.scene_id)
        yaw = quaternion_to_yaw(episode.start_rotation)
        return self._place(np.asarray(episode.start_position, dtype=np.float64), yaw)

    def _place(self, position: ArrayLike, yaw: float) -> Observation:
        p = np.asarray(position, dtype=np.float64).reshape(3).copy()
        g = self.navgrid
        p[1] = g.floor_y
        self.start_snap_distance = 0.0
        if not g.is_navigable(p):
            if not self.config.embodiment.snap_start:
                raise ValueError(f"scene {self.scene.name}: start position {p.tolist()} is not navigable")
            q = g.snap_to_navigable(p)
            self.start_snap_distance = float(math.hypot(q[0] - p[0], q[2] - p[2]))
            log.info(
                "start %s snapped %.3f m to %s", np.round(p, 3).tolist(), self.start_snap_distance, q.tolist()
            )
            p = q
        self._pos = p
        self._yaw = wrap_angle(float(yaw))
        self._step = 0
        self.collisions = 0
        self.path_length = 0.0
        self.last_collided = False
        return self._observe()

    def step(self, action: Action | int) -> Observation:
        """Apply one discrete action (STOP leaves the agent in place); next frame."""
        a = Action(int(action))
        cfg = self.config.embodiment
        self._require()
        self.last_collided = False
        if a == Action.MOVE_FORWARD:
            target = self._pos + cfg.forward_step * heading_vector(self._yaw)
            new, blocked = self.navgrid.move(self._pos, target, allow_sliding=cfg.allow_sliding)
            self.path_length += float(math.hypot(new[0] - self._pos[0], new[2] - self._pos[2]))
            self._pos = new
            if blocked:
                self.collisions += 1
                self.last_collided = True
        elif a == Action.TURN_LEFT:
            self._yaw = wrap_angle(self._yaw + math.radians(cfg.turn_deg))
        elif a == Action.TURN_RIGHT:
            self._yaw = wrap_angle(self._yaw - math.radians(cfg.turn_deg))
        self._step += 1
        return self._observe()

    def _observe(self) -> Observation:
        cur = self._require()
        pose = camera_pose(self._pos, self._yaw, self.config.embodiment.camera_height)
        f = cur.renderer.render(pose)
        return Observation(
            rgb=f.rgb,
            depth=f.depth,
            pose=pose,
            intrinsics=self._intrinsics,
            agent_position=self._pos.copy(),
            agent_yaw=self._yaw,
            semantic=f.semantic,
            step=self._step,
        )

    def render_at(self, position: ArrayLike, yaw: float) -> Observation:
        """A frame from an arbitrary base pose, without moving the agent."""
        cur = self._require()
        p = np.asarray(position, dtype=np.float64).reshape(3)
        pose = camera_pose(p, yaw, self.config.embodiment.camera_height)
        f = cur.renderer.render(pose)
        return Observation(
            f.rgb, f.depth, pose, self._intrinsics, p.copy(), float(yaw), f.semantic, self._step
        )

    # ----------------------------------------------------------------- queries

    def agent_state(self) -> AgentState:
        return AgentState(position=self._pos.copy(), yaw=self._yaw)

    def agent_pose(self) -> NDArray[np.float64]:
        """Camera-to-world 4x4 of the current camera."""
        return camera_pose(self._pos, self._yaw, self.config.embodiment.camera_height)

    def geodesic_distance(self, a: ArrayLike, b: ArrayLike) -> float:
        return self.navgrid.geodesic_distance(a, b)

    def shortest_path(self, a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
        return self.navgrid.shortest_path(a, b)

    def snap_to_navigable(self, p: ArrayLike) -> NDArray[np.float64]:
        return self.navgrid.snap_to_navigable(p)

    def navigable_points(self, points: ArrayLike) -> NDArray[np.bool_]:
        """Whether the body fits at each floor point of ``points`` (N, 3): (N,) bool."""
        return self.navgrid.navigable_points(points)

    def is_navigable(self, p: ArrayLike) -> bool:
        return self.navgrid.is_navigable(p)
