"""Episode replays: a top-down PNG of the final state and an animated GIF.

:class:`EpisodeRecorder` keeps cheap per-step snapshots (pose, current goal,
detections) plus, every ``map_every`` steps, a copy of the 2D map and the
frontier regions. :func:`save_replay` draws them:

* PNG (matplotlib, Agg): the agent's map (free / obstacle / unknown), frontier
  regions coloured by score with a colourbar, the trajectory, start, final
  pose, the selected goal, detections and the goal objects with labels; a
  second panel shows the scene's ground-truth top-down map when given. The
  title carries the query, success, SPL and step count.
* GIF (direct numpy rasterisation + Pillow text, no matplotlib per frame): at
  most ``max_frames`` frames spread over the episode, the last one held.

Inputs are plain arrays. Map grids are ``(nx, nz)`` integer arrays indexed
``[ix, iz]`` with ``origin_xz`` the world (x, z) of the corner of cell
``[0, 0]`` and codes ``UNKNOWN = 0``, ``FREE = 1``, ``OBSTACLE = 2`` (the
occupancy map's ``navigability_2d`` and the planner's convention). Points are
world (N, 3) XYZ or (N, 2) XZ. The view is top-down with world +X to the
right and +Z down (so heading yaw 0, facing -Z, points up the image).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

log = logging.getLogger(__name__)

UNKNOWN, FREE, OBSTACLE = 0, 1, 2


def _xz_rows(p: ArrayLike | None) -> NDArray[np.float64]:
    """(N, 2) XZ from (N, 3) XYZ, (N, 2) XZ, (3,) or (2,); empty (0, 2) for None."""
    if p is None:
        return np.zeros((0, 2))
    a = np.asarray(p, dtype=np.float64)
    if a.size == 0:
        return np.zeros((0, 2))
    if a.ndim == 1:
        a = a[None]
    if a.shape[1] == 3:
        return a[:, [0, 2]].copy()
    if a.shape[1] == 2:
        return a.copy()
    raise ValueError(f"expected (N, 2) XZ or (N, 3) XYZ points, got shape {a.shape}")


@dataclass
class ReplayConfig:
    """Settings of :class:`EpisodeRecorder` and :func:`save_replay`."""

    map_every: int = 5
    """Keep a copy of the map (and frontiers) at most every this many steps."""

    max_frames: int = 80
    """Most GIF frames; steps are subsampled evenly, the last step always shown."""

    frame_ms: int = 100
    """Display time of one GIF frame (ms)."""

    final_hold_ms: int = 2000
    """Display time of the last GIF frame (ms)."""

    gif_max_px: int = 480
    """Longest side of the GIF's map area (pixels)."""

    png_dpi: int = 110
    """Resolution of the PNG."""

    margin_m: float = 0.6
    """World margin (m) around everything drawn."""

    colormap: str = "viridis"
    """Matplotlib colormap of frontier scores."""


@dataclass
class TopdownMap:
    """A 2D map to draw: ``image`` is (nx, nz) integer codes or (nx, nz, 3) uint8 RGB,
    indexed ``[ix, iz]``; ``origin_xz`` (2,) is the world corner of cell [0, 0]."""

    image: NDArray[Any]
    origin_xz: NDArray[np.float64]
    resolution: float

    @property
    def extent_xz(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, z_min, z_max) in world metres."""
        nx, nz = self.image.shape[:2]
        ox, oz = float(self.origin_xz[0]), float(self.origin_xz[1])
        return ox, ox + nx * self.resolution, oz, oz + nz * self.resolution


@dataclass
class FrontierSnapshot:
    """Frontier regions at one step.

    Attributes:
        step: episode step.
        centroids: (K, 2) XZ region centroids.
        scores: (K,) region scores (NaN = no semantic evidence).
        points: (M, 2) XZ member points of all regions.
        point_region: (M,) index into ``centroids`` of each member point.
        selected: index of the selected region, or -1.
    """

    step: int
    centroids: NDArray[np.float64]
    scores: NDArray[np.float64]
    points: NDArray[np.float64]
    point_region: NDArray[np.int64]
    selected: int = -1


@dataclass
class EpisodeRecorder:
    """Collects what a replay needs, step by step (cheap: a pose per step, a map copy
    every ``config.map_every`` steps)."""

    config: ReplayConfig = field(default_factory=ReplayConfig)
    query: str = ""
    steps: list[int] = field(default_factory=list)
    positions: list[NDArray[np.float64]] = field(default_factory=list)
    yaws: list[float] = field(default_factory=list)
    goals: list[NDArray[np.float64] | None] = field(default_factory=list)
    detections: list[NDArray[np.float64]] = field(default_factory=list)
    maps: list[tuple[int, TopdownMap]] = field(default_factory=list)
    frontiers: list[FrontierSnapshot] = field(default_factory=list)
    goal_points: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 2)))
    goal_labels: list[str] = field(default_factory=list)
    success: bool | None = None
    spl: float | None = None
    info: dict[str, Any] = field(default_factory=dict)

    # -- recording ---------------------------------------------------------

    def record_step(
        self,
        step: int,
        position: ArrayLike,
        yaw: float,
        goal: ArrayLike | None = None,
        detections: ArrayLike | None = None,
    ) -> None:
        """Agent pose at ``step``: ``position`` (3,) or (2,), ``yaw`` (rad); the
        current navigation goal (3,)/(2,) or None; detected goal points (D, 3)/(D, 2)."""
        self.steps.append(int(step))
        self.positions.append(_xz_rows(position)[0])
        self.yaws.append(float(yaw))
        self.goals.append(None if goal is None else _xz_rows(goal)[0])
        self.detections.append(_xz_rows(detections))

    def wants_map(self, step: int) -> bool:
        """Whether :meth:`record_map` at ``step`` would keep a copy (so callers can
        skip building the grid otherwise)."""
        if not self.maps:
            return True
        return int(step) - self.maps[-1][0] >= self.config.map_every

    def record_map(
        self, step: int, classes: ArrayLike, origin_xz: ArrayLike, resolution: float, force: bool = False
    ) -> bool:
        """Keep a copy of the (nx, nz) code grid if due (or ``force``); True if kept."""
        if not (force or self.wants_map(step)):
            return False
        grid = np.array(classes, dtype=np.uint8, copy=True)
        if grid.ndim != 2:
            raise ValueError(f"classes must be (nx, nz), got shape {grid.shape}")
        self.maps.append((int(step), TopdownMap(grid, _xz_rows(origin_xz)[0], float(resolution))))
        return True

    def record_frontiers(
        self,
        step: int,
        centroids: ArrayLike,
        scores: ArrayLike | None = None,
        members: list[ArrayLike] | None = None,
        selected: int = -1,
    ) -> None:
        """Frontier regions at ``step``: centroids (K, 3)/(K, 2), scores (K,) (None or
        NaN: no semantic evidence), member points per region (list of (M_k, 3)/(M_k, 2)),
        ``selected`` the chosen region's index or -1."""
        c = _xz_rows(centroids)
        k = len(c)
        s = np.full(k, np.nan) if scores is None else np.asarray(scores, dtype=np.float64).reshape(k)
        if members is not None:
            if len(members) != k:
                raise ValueError(f"{len(members)} member arrays for {k} regions")
            pts = [_xz_rows(m) for m in members]
            points = np.vstack(pts) if pts else np.zeros((0, 2))
            region = np.repeat(np.arange(k), [len(p) for p in pts]).astype(np.int64)
        else:
            points, region = np.zeros((0, 2)), np.zeros(0, np.int64)
        self.frontiers.append(FrontierSnapshot(int(step), c, s, points, region, int(selected)))

    def record(
        self,
        step: int,
        position: ArrayLike,
        yaw: float,
        *,
        classes: ArrayLike | None = None,
        origin_xz: ArrayLike | None = None,
        resolution: float | None = None,
        frontier_centroids: ArrayLike | None = None,
        frontier_scores: ArrayLike | None = None,
        frontier_members: list[ArrayLike] | None = None,
        selected_region: int = -1,
        goal: ArrayLike | None = None,
        detections: ArrayLike | None = None,
    ) -> None:
        """All of one step at once; the map and frontiers are kept only when due."""
        self.record_step(step, position, yaw, goal, detections)
        due = self.wants_map(step)
        if classes is not None and origin_xz is not None and resolution is not None and due:
            self.record_map(step, classes, origin_xz, resolution)
        if frontier_centroids is not None and (due or not self.frontiers):
            self.record_frontiers(
                step, frontier_centroids, frontier_scores, frontier_members, selected_region
            )

    def set_goal_objects(self, points: ArrayLike, labels: list[str] | None = None) -> None:
        """The episode's goal objects: points (G, 3)/(G, 2) and their labels."""
        self.goal_points = _xz_rows(points)
        self.goal_labels = list(labels) if labels is not None else [""] * len(self.goal_points)

    def finish(self, success: bool | None = None, spl: float | None = None, **info: Any) -> None:
        """Episode outcome for the title (``info`` is shown as ``key=value``)."""
        self.success = success
        self.spl = spl
        self.info.update(info)

    # -- queries -----------------------------------------------------------

    @property
    def trajectory(self) -> NDArray[np.float64]:
        """(T, 2) XZ positions of every recorded step."""
        return np.stack(self.positions) if self.positions else np.zeros((0, 2))

    def map_at(self, step: int) -> TopdownMap | None:
        """The latest map kept at or before ``step``."""
        best = None
        for s, m in self.maps:
            if s <= step:
                best = m
        return best

    def frontiers_at(self, step: int) -> FrontierSnapshot | None:
        """The latest frontier snapshot at or before ``step``."""
        best = None
        for f in self.frontiers:
            if f.step <= step:
                best = f
        return best

    def title(self, step: int | None = None) -> str:
        parts = [f'"{self.query}"' if self.query else "episode"]
        if self.success is not None:
            parts.append("SUCCESS" if self.success else "FAILURE")
        if self.spl is not None:
            parts.append(f"SPL {self.spl:.2f}")
        n = len(self.steps)
        parts.append(f"step {step}/{self.steps[-1]}" if step is not None and n else f"{n} steps")
        parts.extend(f"{k}={v}" for k, v in self.info.items())
        return "  |  ".join(parts)


# ----------------------------------------------------------------------------
# Drawing helpers
# ----------------------------------------------------------------------------

_PALETTE = np.array(
    [
        [205, 205, 210],  # UNKNOWN: light grey
        [250, 250, 250],  # FREE: white
        [60, 60, 70],  # OBSTACLE: dark grey
    ],
    dtype=np.uint8,
)
_OTHER = np.array([60, 60, 70], np.uint8)
_PATH_RGB = (230, 80, 20)
_START_RGB = (30, 160, 60)
_GOAL_OBJ_RGB = (200, 20, 160)
_SEL_RGB = (240, 40, 40)
_DET_RGB = (20, 120, 240)


def _mpl(rgb: Any) -> tuple[float, float, float]:
    """Matplotlib colour of a 0-255 RGB triple."""
    r, g, b = (float(v) / 255.0 for v in list(rgb)[:3])
    return r, g, b


def _colourise(image: NDArray[Any]) -> NDArray[np.uint8]:
    """(nx, nz, 3) RGB of a code grid or an RGB image."""
    if image.ndim == 3:
        return np.asarray(image[..., :3], dtype=np.uint8)
    codes = np.asarray(image).astype(np.int64)
    out = np.empty((*codes.shape, 3), np.uint8)
    out[:] = _OTHER
    ok = (codes >= 0) & (codes < len(_PALETTE))
    out[ok] = _PALETTE[codes[ok]]
    return out


def _extent(
    rec: EpisodeRecorder, scene: TopdownMap | None, margin: float
) -> tuple[float, float, float, float]:
    """(x0, x1, z0, z1) covering every map, path point, goal and frontier."""
    xs: list[float] = []
    zs: list[float] = []
    for _, m in rec.maps[-1:] + ([(0, scene)] if scene is not None else []):
        e = m.extent_xz
        xs += [e[0], e[1]]
        zs += [e[2], e[3]]
    pts = [rec.trajectory, rec.goal_points]
    pts += [f.centroids for f in rec.frontiers[-1:]]
    pts += [g[None] for g in rec.goals if g is not None]
    for p in pts:
        if len(p):
            xs += [float(p[:, 0].min()), float(p[:, 0].max())]
            zs += [float(p[:, 1].min()), float(p[:, 1].max())]
    # Earlier maps may lie outside the last one (maps can shrink after a reset).
    for _, m in rec.maps[:-1]:
        e = m.extent_xz
        xs += [e[0], e[1]]
        zs += [e[2], e[3]]
    if not xs:
        return -1.0, 1.0, -1.0, 1.0
    return min(xs) - margin, max(xs) + margin, min(zs) - margin, max(zs) + margin


def _score_norm(rec: EpisodeRecorder) -> tuple[float, float]:
    vals = [f.scores[np.isfinite(f.scores)] for f in rec.frontiers]
    allv = np.concatenate(vals) if vals else np.zeros(0)
    if allv.size == 0:
        return 0.0, 1.0
    lo, hi = float(allv.min()), float(allv.max())
    if hi - lo < 1e-9:
        hi = lo + 1e-3
    return lo, hi


# ----------------------------------------------------------------------------
# PNG (matplotlib)
# ----------------------------------------------------------------------------


def _draw_png(rec: EpisodeRecorder, out_png: Path, scene: TopdownMap | None) -> None:
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt
    from matplotlib.colors import Normalize
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    cfg = rec.config
    x0, x1, z0, z1 = _extent(rec, scene, cfg.margin_m)
    panels = 2 if scene is not None else 1
    aspect = (x1 - x0) / max(z1 - z0, 1e-6)
    h = 7.0
    w = min(max(h * aspect, 4.0), 11.0)
    fig, axes = plt.subplots(
        1, panels, figsize=(w * panels + 1.2, h + 1.2), squeeze=False, layout="constrained"
    )
    cmap = plt.get_cmap(cfg.colormap)
    lo, hi = _score_norm(rec)
    norm = Normalize(lo, hi)
    last_step = rec.steps[-1] if rec.steps else 0
    traj = rec.trajectory
    fr = rec.frontiers_at(last_step)
    goal = next((g for g in reversed(rec.goals) if g is not None), None)

    def draw_common(ax: Any) -> None:
        if len(traj):
            ax.plot(traj[:, 0], traj[:, 1], "-", color=_mpl(_PATH_RGB), lw=2.0, zorder=5)
            ax.plot(*traj[0], "o", ms=10, color=_mpl(_START_RGB), mec="k", zorder=7)
            yaw = rec.yaws[-1]
            d = np.array([-math.sin(yaw), -math.cos(yaw)]) * 0.5
            ax.annotate(
                "", xy=traj[-1] + d, xytext=traj[-1], zorder=8,
                arrowprops={"arrowstyle": "-|>", "color": "k", "lw": 2.0},
            )
            ax.plot(*traj[-1], "o", ms=7, color="k", zorder=8)
        for p, lab in zip(rec.goal_points, rec.goal_labels, strict=False):
            ax.plot(*p, "X", ms=13, color=_mpl(_GOAL_OBJ_RGB), mec="w", mew=1.2, zorder=9)
            if lab:
                ax.annotate(lab, p, xytext=(6, 6), textcoords="offset points", fontsize=9,
                            color=_mpl(_GOAL_OBJ_RGB), weight="bold", zorder=9)
        if goal is not None:
            ax.plot(*goal, "*", ms=18, color=_mpl(_SEL_RGB), mec="k", zorder=10)
        dets = [d for d in rec.detections if len(d)]
        if dets:
            dd = np.vstack(dets)
            ax.plot(dd[:, 0], dd[:, 1], "P", ms=9, mec="k", mew=0.8, color=_mpl(_DET_RGB), zorder=6)
        ax.set_xlim(x0, x1)
        ax.set_ylim(z1, z0)  # +Z down
        ax.set_aspect("equal")
        ax.set_xlabel("x (m)")
        ax.set_ylabel("z (m)")

    # Panel 1: the agent's own map with frontier regions.
    ax = axes[0, 0]
    ax.set_facecolor(_mpl(_PALETTE[UNKNOWN]))
    m = rec.map_at(last_step)
    if m is not None:
        e = m.extent_xz
        ax.imshow(np.transpose(_colourise(m.image), (1, 0, 2)), extent=(e[0], e[1], e[3], e[2]),
                  interpolation="nearest", zorder=1)
    if fr is not None and len(fr.centroids):
        if len(fr.points):
            ps = fr.scores[fr.point_region]
            col = np.where(np.isfinite(ps)[:, None], cmap(norm(np.nan_to_num(ps, nan=lo))),
                           np.array([[0.55, 0.55, 0.55, 1.0]]))
            ax.scatter(fr.points[:, 0], fr.points[:, 1], s=6, c=col, marker="s", lw=0, zorder=3)
        ok = np.isfinite(fr.scores)
        ax.scatter(fr.centroids[ok, 0], fr.centroids[ok, 1], s=70, c=fr.scores[ok], cmap=cmap, norm=norm,
                   edgecolors="k", linewidths=1.0, zorder=4)
        ax.scatter(fr.centroids[~ok, 0], fr.centroids[~ok, 1], s=50, c="0.55", edgecolors="k",
                   linewidths=1.0, zorder=4)
        if 0 <= fr.selected < len(fr.centroids):
            ax.scatter(*fr.centroids[fr.selected], s=260, facecolors="none",
                       edgecolors=_mpl(_SEL_RGB), linewidths=2.5, zorder=4)
    draw_common(ax)
    ax.set_title("agent's map and frontier regions", fontsize=10)
    sm = plt.cm.ScalarMappable(norm=norm, cmap=cmap)
    cb = fig.colorbar(sm, ax=axes[0, 0], fraction=0.04, pad=0.02)
    cb.set_label("frontier region score")

    if scene is not None:
        ax2 = axes[0, 1]
        e = scene.extent_xz
        ax2.set_facecolor("0.85")
        ax2.imshow(np.transpose(_colourise(scene.image), (1, 0, 2)), extent=(e[0], e[1], e[3], e[2]),
                   interpolation="nearest", zorder=1)
        draw_common(ax2)
        ax2.set_title("scene (ground truth)", fontsize=10)

    handles = [
        Patch(facecolor=_mpl(_PALETTE[FREE]), edgecolor="0.5", label="free"),
        Patch(facecolor=_mpl(_PALETTE[OBSTACLE]), label="obstacle"),
        Patch(facecolor=_mpl(_PALETTE[UNKNOWN]), edgecolor="0.5", label="unknown"),
        Line2D([], [], color=_mpl(_PATH_RGB), lw=2, label="path"),
        Line2D([], [], marker="o", ls="", ms=9, color=_mpl(_START_RGB), mec="k", label="start"),
        Line2D([], [], marker="o", ls="", ms=7, color="k", label="final pose"),
        Line2D([], [], marker="X", ls="", ms=11, color=_mpl(_GOAL_OBJ_RGB), label="goal object"),
        Line2D([], [], marker="*", ls="", ms=14, color=_mpl(_SEL_RGB), mec="k", label="selected goal"),
        Line2D([], [], marker="o", ls="", ms=8, color=cmap(0.7), mec="k", label="frontier region"),
        Line2D([], [], marker="P", ls="", ms=9, mec="k", mew=0.8, color=_mpl(_DET_RGB), label="detection"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=5, fontsize=9, frameon=False)
    fig.suptitle(rec.title(), fontsize=12)
    fig.savefig(out_png, dpi=cfg.png_dpi)
    plt.close(fig)


# ----------------------------------------------------------------------------
# GIF (numpy rasterisation)
# ----------------------------------------------------------------------------


class _Canvas:
    """World XZ -> pixel mapping of one frame (+X right, +Z down)."""

    def __init__(self, extent: tuple[float, float, float, float], max_px: int) -> None:
        self.x0, x1, self.z0, z1 = extent
        self.m_per_px = max(x1 - self.x0, z1 - self.z0) / max_px
        self.w = max(1, math.ceil((x1 - self.x0) / self.m_per_px))
        self.h = max(1, math.ceil((z1 - self.z0) / self.m_per_px))

    def to_px(self, xz: NDArray[np.float64]) -> NDArray[np.float64]:
        """(N, 2) (col, row) float pixel coordinates of (N, 2) XZ points."""
        return np.stack([(xz[:, 0] - self.x0) / self.m_per_px, (xz[:, 1] - self.z0) / self.m_per_px], axis=1)

    def background(self, m: TopdownMap | None) -> NDArray[np.uint8]:
        """(h, w, 3) RGB of map ``m`` on this canvas (cached per map snapshot)."""
        key = id(m)
        cache: dict[int, NDArray[np.uint8]] = self.__dict__.setdefault("_bg", {})
        if key not in cache:
            cache.clear()  # frames come in step order: one snapshot live at a time
            cache[key] = self._background(m)
        return cache[key].copy()

    def _background(self, m: TopdownMap | None) -> NDArray[np.uint8]:
        img = np.empty((self.h, self.w, 3), np.uint8)
        img[:] = _PALETTE[UNKNOWN]
        if m is None:
            return img
        rgb = _colourise(m.image)
        cols = self.x0 + (np.arange(self.w) + 0.5) * self.m_per_px
        rows = self.z0 + (np.arange(self.h) + 0.5) * self.m_per_px
        ix = np.floor((cols - m.origin_xz[0]) / m.resolution).astype(np.int64)
        iz = np.floor((rows - m.origin_xz[1]) / m.resolution).astype(np.int64)
        cx = np.flatnonzero((ix >= 0) & (ix < rgb.shape[0]))
        rz = np.flatnonzero((iz >= 0) & (iz < rgb.shape[1]))
        if len(cx) and len(rz):
            sub = rgb[ix[cx]][:, iz[rz]]  # (len(cx), len(rz), 3)
            img[rz[0] : rz[-1] + 1, cx[0] : cx[-1] + 1] = np.transpose(sub, (1, 0, 2))
        return img


def _stamp(
    img: NDArray[np.uint8], px: NDArray[np.float64], radius: float, rgb: Any, ring: float = 0.0
) -> None:
    """Filled disks (or rings of width ``ring`` px) of ``radius`` px at (N, 2) (col, row)
    pixel positions; ``rgb`` is one colour (3,) or one per point (N, 3)."""
    if len(px) == 0:
        return
    r = math.ceil(radius)
    off = np.arange(-r, r + 1)
    oy, ox = np.meshgrid(off, off, indexing="ij")
    d2 = ox**2 + oy**2
    keep = d2 <= radius**2 + 1e-9
    if ring > 0:
        keep &= d2 >= max(radius - ring, 0.0) ** 2
    ox, oy = ox[keep], oy[keep]
    c = np.rint(px).astype(np.int64)
    cols = (c[:, 0:1] + ox[None]).ravel()
    rows = (c[:, 1:2] + oy[None]).ravel()
    ok = (cols >= 0) & (cols < img.shape[1]) & (rows >= 0) & (rows < img.shape[0])
    col = np.asarray(rgb, dtype=np.uint8)
    if col.ndim == 2:
        col = np.repeat(col, len(ox), axis=0)[ok]
    img[rows[ok], cols[ok]] = col


def _polyline_px(px: NDArray[np.float64], spacing: float = 0.5) -> NDArray[np.float64]:
    """Dense samples (K, 2) along a pixel polyline (N, 2)."""
    if len(px) < 2:
        return px
    seg = np.diff(px, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(seg[:, 0], seg[:, 1]) / spacing).astype(np.int64))
    idx = np.repeat(np.arange(len(seg)), n)
    t = (np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n, n)
    return np.vstack([px[idx] + seg[idx] * t[:, None], px[-1:]])


def _cross(img: NDArray[np.uint8], px: NDArray[np.float64], size: float, rgb: tuple[int, int, int]) -> None:
    for p in px:
        for d in (np.array([1.0, 1.0]), np.array([1.0, -1.0])):
            line = _polyline_px(np.stack([p - d * size, p + d * size]))
            _stamp(img, line, 1.2, rgb)


def _render_frame(
    rec: EpisodeRecorder, k: int, canvas: _Canvas, cmap_lut: NDArray[np.uint8], norm: tuple[float, float]
) -> NDArray[np.uint8]:
    """RGB frame (h, w, 3) of recorded step index ``k``."""
    step = rec.steps[k]
    img = canvas.background(rec.map_at(step))
    scale = 1.0 / canvas.m_per_px  # px per metre
    fr = rec.frontiers_at(step)
    lo, hi = norm
    if fr is not None and len(fr.centroids):

        def colour(s: NDArray[np.float64]) -> NDArray[np.uint8]:
            t = np.clip((np.nan_to_num(s, nan=lo) - lo) / (hi - lo), 0.0, 1.0)
            c = cmap_lut[np.rint(t * 255).astype(np.int64)]
            c[~np.isfinite(s)] = (140, 140, 140)
            return c

        if len(fr.points):
            pc = colour(fr.scores[fr.point_region])
            pp = np.rint(canvas.to_px(fr.points)).astype(np.int64)
            ok = (pp[:, 0] >= 0) & (pp[:, 0] < canvas.w) & (pp[:, 1] >= 0) & (pp[:, 1] < canvas.h)
            rr = max(1, round(0.04 * scale))
            for dy in range(-rr + 1, rr):
                for dx in range(-rr + 1, rr):
                    r = np.clip(pp[ok, 1] + dy, 0, canvas.h - 1)
                    c = np.clip(pp[ok, 0] + dx, 0, canvas.w - 1)
                    img[r, c] = pc[ok]
        cp = canvas.to_px(fr.centroids)
        rc = max(3.0, 0.12 * scale)
        _stamp(img, cp, rc + 1.5, (0, 0, 0))
        _stamp(img, cp, rc, colour(fr.scores))
    traj = canvas.to_px(rec.trajectory[: k + 1])
    _stamp(img, _polyline_px(traj), max(1.0, 0.03 * scale), _PATH_RGB)
    _stamp(img, traj[:1], max(4.0, 0.12 * scale), _START_RGB)
    gp = canvas.to_px(rec.goal_points)
    _cross(img, gp, max(4.0, 0.15 * scale), _GOAL_OBJ_RGB)
    dets = [d for d in rec.detections[: k + 1] if len(d)]
    if dets:
        _cross(img, canvas.to_px(np.vstack(dets)), max(2.5, 0.06 * scale), _DET_RGB)
    g = rec.goals[k]
    if g is not None:
        gpx = canvas.to_px(g[None])
        rg = max(7.0, 0.25 * scale)
        _stamp(img, gpx, rg + 1.0, (0, 0, 0), ring=4.0)
        _stamp(img, gpx, rg, _SEL_RGB, ring=2.5)
        _stamp(img, gpx, 1.5, _SEL_RGB)
    # Agent: disk plus heading tick.
    pos = traj[-1]
    yaw = rec.yaws[k]
    d = np.array([-math.sin(yaw), -math.cos(yaw)]) * max(8.0, 0.4 * scale)
    _stamp(img, _polyline_px(np.stack([pos, pos + d])), max(1.2, 0.03 * scale), (0, 0, 0))
    _stamp(img, pos[None], max(4.0, 0.15 * scale), (0, 0, 0))
    _stamp(img, pos[None], max(2.5, 0.1 * scale), (255, 210, 0))
    return img


def _add_banner(frames: list[NDArray[np.uint8]], texts: list[str], cmap_lut: NDArray[np.uint8],
                norm: tuple[float, float]) -> list[NDArray[np.uint8]]:
    """Frames with a title line on top and a two-row legend (with a score ramp) below."""
    from PIL import Image, ImageDraw, ImageFont

    font: Any
    try:
        font = ImageFont.load_default(13)
    except TypeError:  # Pillow < 10.1
        font = ImageFont.load_default()
    h, w = frames[0].shape[:2]
    top, bottom = 22, 40
    legend = [
        ("path", _PATH_RGB), ("start", _START_RGB), ("agent", (255, 210, 0)), ("goal object", _GOAL_OBJ_RGB),
        ("selected goal", _SEL_RGB), ("detection", _DET_RGB),
    ]
    strip = Image.new("RGB", (w, bottom), (255, 255, 255))
    draw = ImageDraw.Draw(strip)
    x = 6
    for label, rgb in legend:
        draw.rectangle((x, 4, x + 10, 14), fill=rgb, outline=(0, 0, 0))
        x += 14
        draw.text((x, 2), label, fill=(0, 0, 0), font=font)
        x += int(draw.textlength(label, font=font)) + 10
    label = f"frontier score  {norm[0]:.2f}"
    draw.text((6, 21), label, fill=(0, 0, 0), font=font)
    x0 = 10 + int(draw.textlength(label, font=font))
    ramp_w = max(40, min(160, w - x0 - 80))
    ramp = cmap_lut[np.linspace(0, 255, ramp_w).astype(np.int64)]
    strip_np = np.asarray(strip).copy()
    strip_np[23:35, x0 : x0 + ramp_w] = ramp[None]
    strip = Image.fromarray(strip_np)
    draw = ImageDraw.Draw(strip)
    draw.text((x0 + ramp_w + 4, 21), f"{norm[1]:.2f}   (grey: no evidence)", fill=(0, 0, 0), font=font)
    out = []
    for f, text in zip(frames, texts, strict=True):
        canvas = Image.new("RGB", (w, h + top + bottom), (255, 255, 255))
        canvas.paste(Image.fromarray(f), (0, top))
        canvas.paste(strip, (0, h + top))
        ImageDraw.Draw(canvas).text((6, 4), text, fill=(0, 0, 0), font=font)
        out.append(np.asarray(canvas))
    return out


def _frame_indices(n: int, max_frames: int) -> NDArray[np.int64]:
    if n <= max_frames:
        return np.arange(n, dtype=np.int64)
    return np.unique(np.rint(np.linspace(0, n - 1, max_frames)).astype(np.int64))


def _gif_palette(cmap_lut: NDArray[np.uint8]) -> tuple[NDArray[np.uint8], NDArray[np.uint8]]:
    """A fixed <= 256-colour palette (P, 3) for every frame and a 32^3 RGB -> index LUT.

    Map colours, marker colours, 64 colormap samples and a grey ramp (for
    antialiased text) cover everything drawn, so nearest-palette mapping is
    exact for flat colours and needs no per-frame quantisation.
    """
    fixed = [*_PALETTE.tolist(), _OTHER.tolist(), list(_PATH_RGB), list(_START_RGB), list(_GOAL_OBJ_RGB),
             list(_SEL_RGB), list(_DET_RGB), [255, 210, 0], [140, 140, 140], [255, 255, 255], [0, 0, 0]]
    greys = [[v, v, v] for v in np.linspace(0, 255, 24).astype(int)]
    cm = cmap_lut[np.linspace(0, 255, 64).astype(int)].tolist()
    pal = np.unique(np.array(fixed + greys + cm, dtype=np.int64), axis=0)
    from scipy.spatial import cKDTree

    q = np.arange(32) * 8 + 4
    grid = np.stack(np.meshgrid(q, q, q, indexing="ij"), axis=-1).reshape(-1, 3)
    _, nearest = cKDTree(pal.astype(np.float64)).query(grid.astype(np.float64))
    lut = np.asarray(nearest, dtype=np.uint8).reshape(32, 32, 32)
    return pal.astype(np.uint8), lut


def _to_indices(
    frame: NDArray[np.uint8], pal: NDArray[np.uint8], lut: NDArray[np.uint8]
) -> NDArray[np.uint8]:
    """Palette indices (h, w) of an RGB frame: exact palette colours map to themselves."""
    idx = lut[frame[..., 0] >> 3, frame[..., 1] >> 3, frame[..., 2] >> 3]
    return np.asarray(idx, dtype=np.uint8)


def _draw_gif(rec: EpisodeRecorder, out_gif: Path, scene: TopdownMap | None) -> None:
    from matplotlib import colormaps
    from PIL import Image

    cfg = rec.config
    if not rec.steps:
        raise ValueError("nothing recorded: call record_step() at least once")
    canvas = _Canvas(_extent(rec, scene, cfg.margin_m), cfg.gif_max_px)
    cmap_lut = (colormaps[cfg.colormap](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)
    pal, lut = _gif_palette(cmap_lut)
    # Snap the colormap to the palette so frontier colours stay exact.
    cmap_lut = pal[_to_indices(cmap_lut[None], pal, lut)[0]]
    norm = _score_norm(rec)
    idx = _frame_indices(len(rec.steps), cfg.max_frames)
    frames = [_render_frame(rec, int(k), canvas, cmap_lut, norm) for k in idx]
    frames = _add_banner(frames, [rec.title(rec.steps[int(k)]) for k in idx], cmap_lut, norm)
    flat_pal = np.zeros(768, np.uint8)
    flat_pal[: 3 * len(pal)] = pal.reshape(-1)
    images = []
    for f in frames:
        im = Image.fromarray(_to_indices(f, pal, lut), mode="P")
        im.putpalette(flat_pal.tolist())
        images.append(im)
    durations = [cfg.frame_ms] * len(images)
    durations[-1] = cfg.final_hold_ms
    images[0].save(out_gif, save_all=True, append_images=images[1:], duration=durations, loop=0,
                   optimize=False, disposal=1)


def save_replay(
    recorder: EpisodeRecorder,
    out_png: str | Path | None,
    out_gif: str | Path | None,
    scene_topdown: TopdownMap | None = None,
) -> None:
    """Write the final-state PNG and/or the animated GIF (either path may be None).

    Args:
        recorder: what was recorded during the episode.
        out_png: PNG path (a top-down figure of the final state).
        out_gif: GIF path (at most ``recorder.config.max_frames`` frames).
        scene_topdown: optional ground-truth top-down map of the scene (codes or
            RGB, see :class:`TopdownMap`), drawn as a second PNG panel.
    """
    t0 = time.perf_counter()
    if out_png is not None:
        p = Path(out_png)
        p.parent.mkdir(parents=True, exist_ok=True)
        _draw_png(recorder, p, scene_topdown)
    t1 = time.perf_counter()
    if out_gif is not None:
        g = Path(out_gif)
        g.parent.mkdir(parents=True, exist_ok=True)
        _draw_gif(recorder, g, scene_topdown)
    log.info("replay written in %.2f s (png %.2f s, gif %.2f s)", time.perf_counter() - t0, t1 - t0,
             time.perf_counter() - t1)
