"""Habitat ObjectNav view points of goal objects: navigable poses from which the object is seen.

habitat-lab's ObjectNav-v1 goals carry ``view_points``: agent states (base position on the
navigable floor, rotation as a quaternion x, y, z, w) near the object, each with the ``iou``,
the share of the camera image that the object covers from there; its success criterion is the
geodesic distance to the nearest view point. habitat-lab makes them from a grid of candidate
positions (0.15 m cells) within 1 m of the object's box, keeps the navigable ones on a large
enough island, turns the agent towards the object and keeps a pose whose rendered semantic
image shows the object on at least 0.1 % of its pixels; the list is sorted by ``iou``,
largest first. :func:`object_view_points` does the same on the built-in simulator: the
navigable grid's largest component stands for habitat-lab's island test, and the coverage is
read from one level view at the embodiment's camera height (habitat-lab sums three tilted
views), rendered at :attr:`ViewPointConfig.width` x :attr:`ViewPointConfig.height`.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from r2f.eval.episodes import ViewPoint
from r2f.eval.metrics import geodesic_distance_to_points, view_point_positions
from r2f.geometry import camera_pose, yaw_to_quaternion
from r2f.scene.model import Scene, SceneObject
from r2f.sim.config import SimConfig
from r2f.sim.navigation import NavGrid
from r2f.sim.renderer import Renderer
from r2f.types import Episode, Goal

__all__ = ["ViewPointConfig", "ViewPointFinder", "add_view_points", "object_view_points"]


@dataclass(frozen=True)
class ViewPointConfig:
    """How view points are sampled (habitat-lab's values where it has one)."""

    max_distance: float = 1.0
    """Largest planar distance (m) from the object's box to a view point (habitat-lab: 1.0)."""
    cell_size: float = 0.15
    """Spacing (m) of the candidate grid around the object (habitat-lab: 0.15)."""
    min_coverage: float = 0.001
    """Smallest share of the image the object must cover for a pose to count (habitat-lab: 0.001)."""
    width: int = 160
    """Width (pixels) of the coverage image (the share hardly depends on resolution; 160 x 120
    keeps a house's view points to seconds)."""
    height: int = 120
    """Height (pixels) of the coverage image."""

    def __post_init__(self) -> None:
        if not (self.max_distance > 0 and self.cell_size > 0 and 0 <= self.min_coverage < 1):
            raise ValueError(
                "ViewPointConfig needs max_distance > 0, cell_size > 0 and 0 <= min_coverage < 1"
            )


def _box_distance(points_xz: NDArray[np.float64], obj: SceneObject) -> NDArray[np.float64]:
    """(N,) planar distance (m) from floor points (N, 2) to the object's oriented footprint."""
    local = (points_xz - obj.center[[0, 2]]) @ obj.axes_xz().T  # (N, 2) along the box's own axes
    half = np.array([obj.size[0], obj.size[2]], dtype=np.float64) / 2.0
    outside = np.maximum(np.abs(local) - half, 0.0)
    return np.asarray(np.hypot(outside[:, 0], outside[:, 1]))


class ViewPointFinder:
    """View points of the objects of one scene (a navigable grid and a small renderer, built once).

    Args:
        scene: the house.
        sim_config: the simulator whose navigable grid, camera and height the view points are for.
        config: sampling (:class:`ViewPointConfig`).
        navgrid: the scene's navigable grid, when already built.
    """

    def __init__(
        self,
        scene: Scene,
        sim_config: SimConfig | None = None,
        config: ViewPointConfig | None = None,
        navgrid: NavGrid | None = None,
    ) -> None:
        self.config = config or ViewPointConfig()
        sim = sim_config or SimConfig()
        self._grid = navgrid or NavGrid(scene, sim.nav)
        render = dataclasses.replace(sim.render, width=self.config.width, height=self.config.height)
        self._renderer = Renderer(scene, render)
        self._camera_height = sim.embodiment.camera_height
        self._objects = {o.object_id: o for o in scene.objects}
        self._found: dict[str, list[ViewPoint]] = {}

    @property
    def grid(self) -> NavGrid:
        """The navigable grid the view points stand on."""
        return self._grid

    def __call__(self, object_id: str) -> list[ViewPoint]:
        """View points of the object with the house's id ``object_id``, largest ``iou`` first.

        Raises:
            KeyError: when the house has no such object.
        """
        key = str(object_id)
        if key not in self._found:
            obj = self._objects.get(key)
            if obj is None:
                raise KeyError(f"no object {object_id!r} in the house")
            self._found[key] = object_view_points(
                obj, self._grid, self._renderer, self._camera_height, self.config
            )
        return self._found[key]


def object_view_points(
    obj: SceneObject,
    grid: NavGrid,
    renderer: Renderer,
    camera_height: float,
    config: ViewPointConfig | None = None,
) -> list[ViewPoint]:
    """View points of ``obj`` (module docstring), largest ``iou`` first; empty when none sees it."""
    cfg = config or ViewPointConfig()
    corners = obj.footprint()  # (4, 2)
    lo = corners.min(axis=0) - cfg.max_distance
    hi = corners.max(axis=0) + cfg.max_distance
    xs = np.arange(lo[0], hi[0] + 1e-9, cfg.cell_size)
    zs = np.arange(lo[1], hi[1] + 1e-9, cfg.cell_size)
    gx, gz = np.meshgrid(xs, zs, indexing="ij")
    xz = np.stack([gx.ravel(), gz.ravel()], axis=1)
    xz = xz[_box_distance(xz, obj) <= cfg.max_distance]
    pts = np.column_stack([xz[:, 0], np.full(len(xz), grid.floor_y), xz[:, 1]])
    if len(pts):
        pts = pts[grid.navigable_points(pts)]
    out: list[ViewPoint] = []
    for p in pts:
        if grid.component_of(p) != grid.largest_component:
            continue
        dx, dz = obj.center[0] - p[0], obj.center[2] - p[2]
        yaw = math.atan2(-dx, -dz)  # heading (-sin yaw, -cos yaw) points at the object
        frame = renderer.render(camera_pose(p, yaw, camera_height))
        coverage = float(np.mean(frame.semantic == obj.semantic_id))
        if coverage >= cfg.min_coverage:
            out.append(ViewPoint(p.copy(), yaw_to_quaternion(yaw), coverage))
    out.sort(key=lambda v: -v.iou)
    return out


def add_view_points(
    episodes: Sequence[Episode],
    episodes_file: str | os.PathLike[str] | None = None,
    scenes_dir: str | os.PathLike[str] | None = None,
    sim_config: SimConfig | None = None,
    config: ViewPointConfig | None = None,
) -> list[Episode]:
    """``episodes`` with every goal's view points computed in its house (goals named by the
    house's object ids); each house is loaded once.

    Raises:
        ValueError: naming the episode and the goal whose object id the house lacks.
    """
    from r2f.eval.episodes import GoalWithViewPoints, resolve_scene_ref
    from r2f.scene.procthor import load_scene

    sim = sim_config or SimConfig()
    finders: dict[str, ViewPointFinder] = {}
    out: list[Episode] = []
    for e in episodes:
        ref = resolve_scene_ref(e.scene_id, episodes_file, scenes_dir)
        if ref not in finders:
            finders[ref] = ViewPointFinder(load_scene(ref, config=sim.scene), sim, config)
        goals: list[Goal] = []
        for g in e.goals:
            try:
                vps = finders[ref](g.object_id)
            except KeyError:
                raise ValueError(
                    f"episode {e.episode_id!r} (scene {e.scene_id!r}): goal object {g.object_id!r} "
                    "is not an object id of the house, so its view points cannot be computed"
                ) from None
            goals.append(GoalWithViewPoints(g.object_id, g.object_name, g.object_category, g.position, vps))
        info = dict(e.info)
        points = view_point_positions(goals)
        if len(points):  # Habitat's L*, which the view-point presets check the simulator's against
            info["view_point_geodesic_distance"] = geodesic_distance_to_points(
                finders[ref].grid, e.start_position, points
            )
        out.append(dataclasses.replace(e, goals=goals, info=info))
    return out
