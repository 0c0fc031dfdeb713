"""Configuration of the built-in simulator: scene building, rendering, navigation, agent.

Every threshold of :mod:`r2f.sim` lives here as a dataclass field whose
default is the paper's value (R2F paper, Sec. III, Implementation Details), unless the field's
docstring says otherwise. Named presets reproduce other protocols:

* ``paper``: 640x480, hfov 79, camera 1.25 m, radius 0.18 m, forward 0.25 m,
  turn 15 deg, r_max 3.5 m, no sliding.
* ``authors_code``: the authors' released code: hfov 90, radius 0.1 m,
  turn 10 deg, sliding on.
* ``habitat``: habitat-lab ObjectNav HM3D: hfov 79, camera 0.88 m, radius
  0.18 m, turn 30 deg, depth 5.0 m, no sliding.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

from r2f.checks import Checked, ranged
from r2f.scene.config import SceneConfig


@dataclass
class RenderConfig(Checked):
    """Camera, shading and backend of the renderer."""

    width: int = ranged(640, ge=1, le=8192)
    """Image width (pixels)."""

    height: int = ranged(480, ge=1, le=8192)
    """Image height (pixels)."""

    hfov_deg: float = ranged(79.0, gt=0.0, lt=180.0)
    """Horizontal field of view (degrees)."""

    r_max: float = ranged(3.5, gt=0.0, le=1000.0)
    """Depth range (m): z-depth beyond it is written as ``inf`` (semantics are not clipped)."""

    r_min: float = ranged(0.0, ge=0.0, le=1000.0)
    """Minimum depth (m): returns closer than this are written as ``nan`` (invalid);
    0 keeps every return."""

    ambient: float = ranged(0.45, ge=0.0, le=1.0)
    """Ambient share of the Lambert shading (0..1)."""

    light_direction: tuple[float, float, float] = ranged((0.35, 1.0, 0.55), ge=-1e3, le=1e3)
    """World direction *towards* the key light (normalised on use); shading is
    two-sided: ``ambient + (1 - ambient) * |n . l|``."""

    sky_color: tuple[int, int, int] = ranged((200, 220, 255), ge=0, le=255)
    """RGB of pixels whose ray hits nothing (through a window, outside)."""

    n_threads: int = ranged(0, ge=0, le=1024)
    """Threads of the Open3D ray caster; 0 uses every core (``os.cpu_count()``)."""

    backend: Literal["raster", "raycast"] = "raster"
    """How :meth:`Renderer.render` makes frames: ``"raster"``, the numba z-buffer
    rasteriser (:mod:`r2f.sim.rasterizer`, several times faster on small scenes), or
    ``"raycast"``, one Open3D ray cast per pixel (the reference). Both sample the
    same pixel centres and agree except within rounding of triangle edges.
    ``Renderer.cast`` (arbitrary rays) always uses Open3D."""

    raster_near: float = ranged(1e-3, gt=0.0, le=10.0)
    """Near clipping plane (m along the optical axis) of the rasteriser: geometry
    closer than this is not drawn (the ray caster would still see it)."""

    raster_edge_tolerance: float = ranged(1e-6, ge=0.0, le=0.5)
    """Pixels whose centre lies within this many pixels outside a triangle edge are
    still covered, so rounding never opens a crack between triangles that meet at
    an edge or a T-junction (over-covering by 1e-6 px changes nothing visible)."""

    def check(self) -> None:
        if self.r_min >= self.r_max:
            raise ValueError(f"r_min ({self.r_min}) must be below r_max ({self.r_max})")


@dataclass
class NavConfig(Checked):
    """The navigable grid (the built-in equivalent of Habitat's navmesh)."""

    resolution: float = ranged(0.05, gt=0.0, le=1.0)
    """Grid cell size (m)."""

    agent_radius: float = ranged(0.18, ge=0.0, le=5.0)
    """Radius (m) of the agent's cylindrical body."""

    agent_height: float = ranged(1.5, gt=0.0, le=10.0)
    """Height (m) of the agent's body: geometry lower than this blocks it."""

    step_height: float = ranged(0.05, ge=0.0, le=5.0)
    """Door holes whose bottom is at most this high (m) above the floor can be walked through."""

    clearance_margin: float | None = ranged(None, ge=0.0, le=5.0)
    """Extra clearance (m) a cell centre needs beyond ``agent_radius`` to be navigable.
    ``None`` uses one ``resolution``, which guarantees that every point within a
    navigable cell (and on a motion sampled at half-cell spacing) keeps the full
    radius from every wall and obstacle."""

    border: float = ranged(0.5, ge=0.0, le=100.0)
    """Margin (m) of the grid around the house's floor."""

    max_snap_distance: float = ranged(5.0, ge=0.0, le=1000.0)
    """``snap_to_navigable`` looks this far (m) for a navigable cell; it raises
    ``ValueError`` when none is found."""

    path_simplify: bool = True
    """Simplify ``shortest_path`` waypoints by line-of-sight shortcuts on the grid."""

    geodesic_cache_size: int = ranged(16, ge=1, le=100000)
    """How many single-source distance fields ``geodesic_distance`` keeps (LRU)."""

    geodesic_mode: Literal["grid", "smoothed"] = "grid"
    """``"grid"``: the 8-connected grid path length (overestimates straight-line
    stretches by up to 8 %, about 4.5 % on average over the shared houses);
    ``"smoothed"``: the length of that path after line-of-sight shortcuts, close to
    the Euclidean shortest path a navmesh gives (about twice the query time). The
    default stays ``"grid"`` because episode files made so far used it."""

    geodesic_smooth_candidates: int = ranged(4, ge=1, le=1000)
    """With ``"smoothed"``, how many of the targets nearest on the grid are smoothed
    (only those whose grid distance is within the grid's worst-case 8.24 % of the best)."""

    @property
    def margin(self) -> float:
        """Effective clearance margin (m)."""
        return self.resolution if self.clearance_margin is None else self.clearance_margin


@dataclass
class EmbodimentConfig(Checked):
    """Discrete actions and the camera rig."""

    forward_step: float = ranged(0.25, gt=0.0, le=5.0)
    """``move_forward`` distance (m)."""

    turn_deg: float = ranged(15.0, gt=0.0, le=180.0)
    """``turn_left`` / ``turn_right`` angle (degrees)."""

    camera_height: float = ranged(1.25, ge=0.0, le=10.0)
    """Camera height (m) above the agent's base."""

    allow_sliding: bool = False
    """On collision, slide along the obstacle instead of stopping at contact."""

    snap_start: bool = True
    """Snap a start position that is not navigable to the nearest navigable point
    (counted in ``BuiltinSimulator.start_snap_distance``) instead of raising."""


@dataclass
class SimConfig(Checked):
    """Everything the built-in simulator needs."""

    scene: SceneConfig = field(default_factory=SceneConfig)
    render: RenderConfig = field(default_factory=RenderConfig)
    nav: NavConfig = field(default_factory=NavConfig)
    embodiment: EmbodimentConfig = field(default_factory=EmbodimentConfig)

    @classmethod
    def preset(cls, name: str) -> SimConfig:
        """A named preset: ``paper``, ``authors_code`` or ``habitat``."""
        if name == "paper":
            return cls()
        if name == "authors_code":
            return cls(
                render=RenderConfig(hfov_deg=90.0),
                nav=NavConfig(agent_radius=0.1),
                embodiment=EmbodimentConfig(turn_deg=10.0, camera_height=1.25, allow_sliding=True),
            )
        if name == "habitat":
            return cls(
                render=RenderConfig(hfov_deg=79.0, r_max=5.0, r_min=0.5),
                nav=NavConfig(agent_radius=0.18),
                embodiment=EmbodimentConfig(turn_deg=30.0, camera_height=0.88, allow_sliding=False),
            )
        raise ValueError(f"unknown simulator preset {name!r}; choose one of {PRESETS}")

    def replace(self, **changes: object) -> SimConfig:
        """A copy with top-level sections replaced."""
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]


PRESETS: tuple[str, ...] = ("paper", "authors_code", "habitat")
"""Names accepted by :meth:`SimConfig.preset`."""

RENDER_BACKENDS: tuple[str, ...] = ("raster", "raycast")
"""Values accepted by :attr:`RenderConfig.backend`."""
