"""Pictures of scenes: a labelled top-down plan and the rendered views at the start pose."""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Polygon as MplPolygon
from numpy.typing import NDArray

from r2f.geometry import camera_pose, heading_vector
from r2f.scene.model import Scene
from r2f.scene.procthor import SceneRef, load_scene
from r2f.sim.config import SimConfig
from r2f.sim.navigation import NavGrid
from r2f.sim.renderer import Renderer

log = logging.getLogger(__name__)


def plot_scene_topdown(
    scene: Scene,
    out_png: str | os.PathLike[str],
    navgrid: NavGrid | None = None,
    extra: dict[str, Any] | None = None,
    label_objects: bool = True,
    dpi: int = 150,
) -> Path:
    """Write a top-down plan of ``scene`` to ``out_png`` and return its path.

    Shows room floors (named by type), the navigable area (green, when
    ``navgrid`` is given), walls (black), open doors (green gaps marked in
    orange), closed doors (red), windows (blue), object footprints (floor
    obstacles filled, others outlined) labelled by category, and the start pose.

    ``extra`` may hold ``"path"``: (N, 3) points drawn as a line,
    ``"points"``: (N, 3) drawn as dots, and ``"title"``: a string.
    The plot's x axis is world x, its vertical axis world z (pointing down, as
    seen from above with +Y towards the viewer in a left-handed view of ProcTHOR).
    """
    extra = extra or {}
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    pts = np.concatenate([r.polygon for r in scene.rooms]) if scene.rooms else np.zeros((1, 2))
    lo, hi = pts.min(0) - 0.5, pts.max(0) + 0.5
    span = hi - lo
    scale = 10.0 / max(span.max(), 1e-6)
    fig, ax = plt.subplots(figsize=(max(span[0] * scale, 4), max(span[1] * scale, 4)))
    for r in scene.rooms:
        ax.add_patch(
            MplPolygon(r.polygon, closed=True, facecolor="#f3eee6", edgecolor="#c8bfb0", lw=0.5, zorder=0)
        )
        c = r.polygon.mean(0)
        ax.text(c[0], c[1], r.room_type, ha="center", va="center", fontsize=9, color="#9a8f80", zorder=1)
    if navgrid is not None:
        img = np.zeros((*navgrid.shape, 4))
        img[navgrid.navigable] = (0.2, 0.7, 0.3, 0.35)
        lc = navgrid.components == navgrid.largest_component
        img[navgrid.navigable & ~lc] = (0.9, 0.6, 0.1, 0.35)
        res = navgrid.resolution
        ext = (
            navgrid.origin[0],
            navgrid.origin[0] + navgrid.shape[1] * res,
            navgrid.origin[1] + navgrid.shape[0] * res,
            navgrid.origin[1],
        )
        ax.imshow(img, extent=ext, interpolation="nearest", zorder=1)
    for w in scene.walls:
        d = w.direction
        for u0, u1, y0, _y1 in w.solid_rectangles():
            if y0 > 0.05:  # only wall pieces reaching the floor are drawn on the plan
                continue
            a = w.start + u0 * d
            b = w.start + u1 * d
            ax.plot([a[0], b[0]], [a[1], b[1]], color="black", lw=2.0, solid_capstyle="butt", zorder=3)
    for op in scene.openings:
        color = "tab:blue" if op.kind == "window" else ("tab:orange" if op.is_open else "tab:red")
        lw = 1.5 if op.kind == "window" else 3.0
        ax.plot([op.start[0], op.end[0]], [op.start[1], op.end[1]], color=color, lw=lw, zorder=4)
    for o in scene.objects:
        if o.parent_id is not None:
            continue
        fp = o.footprint()
        ax.add_patch(
            MplPolygon(
                fp,
                closed=True,
                facecolor="#8da0cb" if o.is_floor_obstacle else "none",
                edgecolor="#3b4a7a",
                lw=0.8,
                alpha=0.8,
                zorder=5,
            )
        )
        if label_objects:
            ax.text(o.center[0], o.center[2], o.category, fontsize=5, ha="center", va="center", zorder=6)
    if scene.start_position is not None:
        sp = scene.start_position
        h = heading_vector(scene.start_yaw or 0.0)
        ax.plot(sp[0], sp[2], "o", color="crimson", ms=6, zorder=7)
        ax.arrow(sp[0], sp[2], 0.5 * h[0], 0.5 * h[2], width=0.03, color="crimson", zorder=7)
    if "path" in extra and len(extra["path"]):
        p = np.asarray(extra["path"])
        ax.plot(p[:, 0], p[:, 2], "-", color="magenta", lw=1.5, zorder=8)
    if "points" in extra and len(extra["points"]):
        p = np.asarray(extra["points"])
        ax.plot(p[:, 0], p[:, 2], ".", color="magenta", ms=3, zorder=8)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(hi[1], lo[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title(str(extra.get("title", scene.name)), fontsize=8)
    fig.tight_layout()
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    return out


def colorize_depth(depth: NDArray[np.float32], r_max: float) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 picture of a depth image: turbo colours up to ``r_max``, black for inf/nan."""
    d = np.nan_to_num(depth.astype(np.float64), nan=np.inf, posinf=np.inf)
    finite = np.isfinite(d)
    t = np.clip(np.where(finite, d, 0.0) / max(r_max, 1e-6), 0.0, 1.0)
    rgba = plt.get_cmap("turbo")(t)
    img = (rgba[..., :3] * 255).astype(np.uint8)
    img[~finite] = 0
    return img


SCALE_WIDTH_PX = 110
"""Pixels :func:`depth_with_scale` adds right of the depth picture for its colour bar."""


def depth_with_scale(depth: NDArray[np.float32], r_max: float) -> NDArray[np.uint8]:
    """(H, W + :data:`SCALE_WIDTH_PX`, 3) uint8: :func:`colorize_depth` of ``depth`` (its pixels
    unchanged, on the left) and a labelled colour bar from 0 to ``r_max`` metres."""
    from matplotlib.colors import Normalize

    img = colorize_depth(depth, r_max)
    h, w = img.shape[:2]
    total = w + SCALE_WIDTH_PX
    fig = plt.figure(figsize=(total / 100, h / 100), dpi=100, facecolor="white")
    try:
        fig.figimage(img, 0, 0, origin="upper")
        cax = fig.add_axes((w / total + 10 / total, 0.08, 14 / total, 0.84))
        bar = fig.colorbar(
            matplotlib.cm.ScalarMappable(Normalize(0.0, r_max), plt.get_cmap("turbo")), cax=cax
        )
        bar.set_label(f"depth (m); black: none within {r_max:g} m", fontsize=7)
        bar.ax.tick_params(labelsize=7)
        fig.canvas.draw()
        out = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()  # type: ignore[attr-defined]
    finally:
        plt.close(fig)
    return out


def colorize_semantic(semantic: NDArray[np.int32], seed: int = 0) -> NDArray[np.uint8]:
    """(H, W, 3) uint8 picture of instance ids: a random colour per id, black for -1."""
    ids = semantic.astype(np.int64)
    n = int(ids.max()) + 2 if ids.size else 1
    palette = np.random.default_rng(seed).integers(40, 256, size=(n, 3)).astype(np.uint8)
    palette[0] = 0
    return palette[ids + 1]


def render_views(
    scene_ref: SceneRef | Scene,
    out_dir: str | os.PathLike[str],
    config: SimConfig | None = None,
    position: NDArray[np.float64] | None = None,
    yaw: float | None = None,
) -> list[Path]:
    """Render rgb.png, depth.png (colour-mapped, with a colour scale in metres on its right) and
    semantic.png into ``out_dir``.

    The camera stands at ``position``/``yaw`` when given, else at the house's
    start pose (snapped to the navigable grid), else at a navigable point of
    the largest component. Returns the written paths, in that order.
    """
    import imageio.v3 as iio

    cfg = config or SimConfig()
    scene = scene_ref if isinstance(scene_ref, Scene) else load_scene(scene_ref, config=cfg.scene)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if position is None:
        grid = NavGrid(scene, cfg.nav)
        if scene.start_position is not None:
            position = grid.snap_to_navigable(scene.start_position)
        else:
            cells = np.argwhere(grid.components == grid.largest_component)
            if len(cells) == 0:
                raise ValueError(f"scene {scene.name}: no navigable point to render from")
            # The most open cell: the best view of the house.
            k = int(np.argmax(grid.clearance[cells[:, 0], cells[:, 1]]))
            position = grid.cell_to_world(cells[k : k + 1])[0]
    if yaw is None:
        yaw = scene.start_yaw if scene.start_yaw is not None else 0.0
    renderer = Renderer(scene, cfg.render)
    frame = renderer.render(camera_pose(position, yaw, cfg.embodiment.camera_height))
    paths = [out / "rgb.png", out / "depth.png", out / "semantic.png"]
    iio.imwrite(paths[0], frame.rgb)
    iio.imwrite(paths[1], depth_with_scale(frame.depth, cfg.render.r_max))
    iio.imwrite(paths[2], colorize_semantic(frame.semantic))
    log.info("rendered %s at %s yaw %.2f into %s", scene.name, np.round(position, 2).tolist(), yaw, out)
    return paths
