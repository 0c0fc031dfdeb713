"""Rerun recordings (``.rrd``) of episodes and bag runs: one ``step`` timeline, Rerun's conventions.

Entity layout (all under ``world``, which is logged ``RIGHT_HAND_Y_UP``: r2f's world frame is Y up):

* ``world/camera``: camera-to-world transform; ``world/camera/image``: the pinhole (``K``, image
  size, ``camera_xyz = RDF``: r2f's OpenCV optical convention, x right, y down, z forward) with
  ``rgb``, ``depth`` (metres) and ``semantic`` (instance ids, when the frame has them);
* ``similarity`` (a 2D view: the feature map's cosine to the query, max over its forms, one
  pixel per patch);
* ``world/map/occupied``: occupied voxel centres, decimated to ``RerunConfig.max_voxels``;
* ``world/frontiers/regions``: region centroids coloured by score (grey: no evidence yet);
  ``world/frontiers/bins``: one arrow per direction bin with evidence, from the centroid along the
  bin's centre direction, coloured by that bin's score;
* ``world/rays``: a sample of the frame's out-of-range rays (those Semantic Ray Frontiers uses);
* ``world/agent``: position and heading; ``world/agent/trajectory``; ``world/agent/path``: the
  policy's planned path; ``world/goal``: where the policy is heading (target point or exploration
  goal); ``world/detection``: the detector's estimated goal point and the target's visible points;
  ``world/goal_objects``: the episode's ground-truth goal objects (static, when known);
* ``events``: text events for mode changes and the stop; ``plots/detection_score``.

Step ``k`` (called from ``run_episode``'s ``on_step(k, obs, action, agent)``) shows the frame the
agent received after its action ``k`` and the world model built up to that step.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from r2f.geometry import world_directions
from r2f.mapping.occupancy import VoxelClass
from r2f.mapping.ray_frontiers import out_of_range_mask
from r2f.types import Action, Observation

if TYPE_CHECKING:
    from r2f.agent import Agent
    from r2f.policy.state_machine import FrontierNavigationPolicy
    from r2f.world import WorldModel

log = logging.getLogger(__name__)

__all__ = ["RerunConfig", "RerunHook", "RerunLogger", "direction_bin_centers"]


@dataclass(frozen=True)
class RerunConfig:
    """What a recording holds and how densely."""

    timeline: str = "step"
    """Name of the sequence timeline every per-step entity is logged on."""
    max_voxels: int = 20000
    """Occupied voxels logged per map update at most (an even stride over the voxel list)."""
    map_every: int = 1
    """Log the occupied voxels every this many steps (the map is the largest entity)."""
    max_rays: int = 150
    """Out-of-range rays drawn per frame at most (a seeded random sample)."""
    seed: int = 0
    """Seed of the ray sample."""
    voxel_radius_scale: float = 0.5
    """Point radius of a voxel centre as a fraction of the voxel size."""
    bin_arrow_length: float = 0.6
    """Length (m) of a direction-bin arrow."""
    application_id: str = "r2f"


def _score_colors(scores: NDArray[np.float64]) -> NDArray[np.uint8]:
    """Viridis colours of scores normalised over the finite ones; grey for ``nan``."""
    from matplotlib import colormaps

    s = np.asarray(scores, dtype=np.float64)
    out = np.full((len(s), 4), 150, dtype=np.uint8)
    ok = np.isfinite(s)
    if ok.any():
        lo, hi = float(s[ok].min()), float(s[ok].max())
        t = (s[ok] - lo) / (hi - lo) if hi > lo else np.ones(int(ok.sum()))
        out[ok] = (np.asarray(colormaps["viridis"](t)) * 255).astype(np.uint8)
    return out


def direction_bin_centers(bins: NDArray[np.integer[Any]], bin_deg: float) -> NDArray[np.float64]:
    """Unit centre directions (N, 3) of the spherical bins of :func:`r2f.geometry.direction_bins`."""
    step = math.radians(bin_deg)
    n_phi = math.ceil(math.pi / step - 1e-9)
    it, ip = np.divmod(np.asarray(bins, dtype=np.int64), n_phi)
    theta = (it + 0.5) * step - math.pi  # direction_bins shifts atan2(z, x) by +pi
    phi = np.minimum((ip + 0.5) * step, math.pi)
    return np.stack([np.sin(phi) * np.cos(theta), np.cos(phi), np.sin(phi) * np.sin(theta)], axis=1)


class RerunLogger:
    """Writes one recording to ``path`` (``.rrd``); call :meth:`log_step` per step, then :meth:`close`."""

    def __init__(self, path: str | Path, config: RerunConfig | None = None, name: str = "episode") -> None:
        import rerun as rr

        self.rr = rr
        self.config = config or RerunConfig()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(self.config.application_id, recording_id=f"{name}")
        self.rec.save(str(self.path))
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Y_UP, static=True)
        self._rng = np.random.default_rng(self.config.seed)
        self._trajectory: list[NDArray[np.float64]] = []
        self._mode: str | None = None
        self._intrinsics: Any = None
        self.steps_logged = 0

    # -- static ---------------------------------------------------------------
    def log_goal_objects(self, positions: NDArray[np.float64], labels: list[str]) -> None:
        """The episode's ground-truth goal objects (static)."""
        rr = self.rr
        self.rec.log(
            "world/goal_objects",
            rr.Points3D(
                np.asarray(positions, dtype=np.float32), labels=labels, colors=[220, 40, 40], radii=0.12
            ),
            static=True,
        )

    def log_text(self, step: int, text: str, level: str = "INFO") -> None:
        """A text event on the timeline."""
        self.rec.set_time(self.config.timeline, sequence=step)
        self.rec.log("events", self.rr.TextLog(text, level=level))

    # -- per step -------------------------------------------------------------
    def log_step(
        self,
        step: int,
        obs: Observation,
        world: WorldModel,
        policy: FrontierNavigationPolicy | None = None,
        action: Action | None = None,
    ) -> None:
        """Log everything the module docstring lists for one step."""
        rr, rec, cfg = self.rr, self.rec, self.config
        rec.set_time(cfg.timeline, sequence=step)
        self._log_camera(obs, world)
        if step % cfg.map_every == 0:
            self._log_map(world)
        self._log_frontiers(world)
        self._log_rays(obs, world)
        pos = np.asarray(obs.agent_position, dtype=np.float64)
        self._trajectory.append(pos.copy())
        heading = np.array([-math.sin(obs.agent_yaw), 0.0, -math.cos(obs.agent_yaw)]) * 0.4
        rec.log("world/agent", rr.Points3D([pos], colors=[30, 120, 255], radii=0.15))
        rec.log("world/agent/heading", rr.Arrows3D(origins=[pos], vectors=[heading], colors=[30, 120, 255]))
        if len(self._trajectory) > 1:
            rec.log(
                "world/agent/trajectory", rr.LineStrips3D([np.stack(self._trajectory)], colors=[30, 120, 255])
            )
        det = world.detection
        if det is not None:
            rec.log("plots/detection_score", rr.Scalars(float(det.score)))
            if det.consecutive > 0:
                pts = [det.estimated_point()]
                rec.log("world/detection", rr.Points3D(pts, colors=[255, 60, 200], radii=0.12))
                if len(det.target_points):
                    rec.log(
                        "world/detection/target_points",
                        rr.Points3D(det.target_points, colors=[255, 150, 230], radii=0.04),
                    )
            else:
                rec.log("world/detection", rr.Clear(recursive=False))
                rec.log("world/detection/target_points", rr.Clear(recursive=False))
        if policy is not None:
            self._log_policy(step, policy, action)
        self.steps_logged += 1

    def _log_camera(self, obs: Observation, world: WorldModel) -> None:
        rr, rec = self.rr, self.rec
        intr = obs.intrinsics
        rec.log("world/camera", rr.Transform3D(translation=obs.pose[:3, 3], mat3x3=obs.pose[:3, :3]))
        if intr != self._intrinsics:  # the pinhole changes only with the camera
            rec.log(
                "world/camera/image",
                rr.Pinhole(
                    image_from_camera=intr.matrix(),
                    resolution=[intr.width, intr.height],
                    camera_xyz=rr.ViewCoordinates.RDF,
                ),
            )
            self._intrinsics = intr
        rec.log("world/camera/image/rgb", rr.Image(obs.rgb))
        depth = np.where(np.isfinite(obs.depth), obs.depth, 0.0).astype(np.float32)
        rec.log("world/camera/image/depth", rr.DepthImage(depth, meter=1.0))
        if obs.semantic is not None:
            rec.log(
                "world/camera/image/semantic",
                rr.SegmentationImage(np.maximum(obs.semantic, 0).astype(np.int32)),
            )
        if world.features is not None:
            sim = (world.features.features @ world.query_embedding.T.astype(np.float32)).max(axis=-1)
            rec.log("similarity", rr.Image(_similarity_image(sim)))

    def _log_map(self, world: WorldModel) -> None:
        rr, cfg = self.rr, self.config
        occ = world.occupancy
        idx, lo = occ.observed_voxels()
        occupied = idx[occ.classify_log_odds(lo) == VoxelClass.OCCUPIED]
        if len(occupied) > cfg.max_voxels:
            occupied = occupied[:: math.ceil(len(occupied) / cfg.max_voxels)]
        centres = occ.index_to_world(occupied).astype(np.float32)
        # Colour by height so that the floor, furniture and walls read apart.
        y = centres[:, 1] if len(centres) else np.zeros(0)
        colors = _score_colors(y.astype(np.float64)) if len(y) else np.zeros((0, 4), np.uint8)
        self.rec.log(
            "world/map/occupied",
            rr.Points3D(centres, colors=colors, radii=cfg.voxel_radius_scale * occ.voxel_size),
        )

    def _log_frontiers(self, world: WorldModel) -> None:
        rr, rec, cfg = self.rr, self.rec, self.config
        scores = world.region_scores()
        cents = world.region_centroids()
        ids = world.region_ids()
        by_id = dict(zip(scores.ids.tolist(), scores.score.tolist(), strict=True))
        s = np.array([by_id.get(i, np.nan) for i in ids.tolist()], dtype=np.float64)
        labels = [
            f"{i}: {v:.3f}" if math.isfinite(v) else f"{i}" for i, v in zip(ids.tolist(), s, strict=True)
        ]
        rec.log(
            "world/frontiers/regions",
            rr.Points3D(cents.astype(np.float32), colors=_score_colors(s), radii=0.1, labels=labels),
        )
        origins, vectors, bin_scores = [], [], []
        srf = world.ray_frontiers
        q = world.query_embedding.astype(np.float64)
        for rid, c in zip(ids.tolist(), cents, strict=True):
            bins, means, _ = srf.bin_means(rid)
            if len(bins) == 0:
                continue
            norms = np.linalg.norm(means, axis=1, keepdims=True)
            bin_scores.append(((means / np.maximum(norms, 1e-12)) @ q.T).max(axis=1))
            vectors.append(direction_bin_centers(bins, srf.config.bin_deg) * cfg.bin_arrow_length)
            origins.append(np.repeat(c[None], len(bins), axis=0))
        if origins:
            rec.log(
                "world/frontiers/bins",
                rr.Arrows3D(
                    origins=np.concatenate(origins).astype(np.float32),
                    vectors=np.concatenate(vectors).astype(np.float32),
                    colors=_score_colors(np.concatenate(bin_scores)),
                ),
            )
        else:
            rec.log("world/frontiers/bins", rr.Clear(recursive=False))

    def _log_rays(self, obs: Observation, world: WorldModel) -> None:
        rr, cfg = self.rr, self.config
        rf = world.ray_frontiers.config
        mask, _ = out_of_range_mask(obs.depth, rf.r_max, rf.erosion_px)
        flat = np.flatnonzero(mask)
        if len(flat) > cfg.max_rays:
            flat = np.sort(self._rng.choice(len(flat), size=cfg.max_rays, replace=False))
            flat = np.flatnonzero(mask)[flat]
        if len(flat) == 0:
            self.rec.log("world/rays", rr.Clear(recursive=False))
            return
        w = obs.depth.shape[1]
        dirs = world_directions(
            (flat % w).astype(np.float64), (flat // w).astype(np.float64), obs.intrinsics, obs.pose
        )
        o = obs.pose[:3, 3]
        strips = np.stack([np.repeat(o[None], len(dirs), axis=0), o + dirs * rf.r_max], axis=1)
        self.rec.log(
            "world/rays", rr.LineStrips3D(strips.astype(np.float32), colors=[255, 200, 0, 90], radii=0.005)
        )

    def _log_policy(self, step: int, policy: FrontierNavigationPolicy, action: Action | None) -> None:
        rr, rec = self.rr, self.rec
        mode = policy.mode.value
        if mode != self._mode:
            rec.log("events", rr.TextLog(f"mode {self._mode or 'start'} -> {mode}", level="INFO"))
            self._mode = mode
        if action is Action.STOP:
            reason = policy.trace.stop_reason or "stop"
            rec.log("events", rr.TextLog(f"STOP at step {step}: {reason}", level="WARN"))
        path = policy.path
        if path is not None and len(path) > 1:
            rec.log(
                "world/agent/path",
                rr.LineStrips3D([np.asarray(path, dtype=np.float32)], colors=[255, 120, 0]),
            )
        else:
            rec.log("world/agent/path", rr.Clear(recursive=False))
        goal = (
            policy.target_point
            if policy.target_point is not None
            else (policy.goal.target if policy.goal is not None else None)
        )
        if goal is not None:
            rec.log(
                "world/goal",
                rr.Points3D([np.asarray(goal, dtype=np.float32)], colors=[0, 200, 80], radii=0.15),
            )
        else:
            rec.log("world/goal", rr.Clear(recursive=False))

    def close(self) -> None:
        """Flush and close the file."""
        self.rec.flush()
        self.rec.disconnect()


def _similarity_image(sim: NDArray[np.floating[Any]]) -> NDArray[np.uint8]:
    """Cosine similarities (h, w) as a viridis RGB image over [min, max] of the frame."""
    from matplotlib import colormaps

    s = np.asarray(sim, dtype=np.float64)
    lo, hi = float(np.nanmin(s)), float(np.nanmax(s))
    t = (s - lo) / (hi - lo) if hi > lo else np.zeros_like(s)
    return (np.asarray(colormaps["viridis"](t))[..., :3] * 255).astype(np.uint8)


class RerunHook:
    """``on_step`` callback of :func:`r2f.experiment.run_episode`: logs each step to a :class:`RerunLogger`.

    Chain another callback with ``then`` (e.g. the replay recorder).
    """

    def __init__(self, logger: RerunLogger, then: Any = None) -> None:
        self.logger = logger
        self.then = then

    def __call__(self, step: int, obs: Observation, action: Action, agent: Agent) -> None:
        self.logger.log_step(step, obs, agent.world, agent.policy, action)
        if self.then is not None:
            self.then(step, obs, action, agent)


class RecordingRunnerFactory:
    """Picklable episode-runner factory for ``r2f eval --record N``: wraps an
    :class:`~r2f.experiment.EpisodeRunnerFactory` and records the episodes whose ids are in
    ``keys`` ((scene id, episode id) pairs) to ``folder/<recording_name>.rrd`` (the rest run
    without a hook)."""

    def __init__(self, factory: Any, keys: list[tuple[str, str]], folder: str | Path) -> None:
        self.factory = factory
        self.keys = [(str(s), str(i)) for s, i in keys]
        self.folder = str(folder)

    def __call__(self) -> Any:
        fn = self.factory()
        wanted, folder = set(self.keys), Path(self.folder)

        def run(episode: Any) -> dict[str, Any]:
            key = (str(episode.scene_id), str(episode.episode_id))
            if key not in wanted:
                return fn(episode)
            logger = RerunLogger(folder / f"{recording_name(*key)}.rrd", name=str(episode.episode_id))
            logger.log_goal_objects(
                np.stack([g.position for g in episode.goals]), [g.object_category for g in episode.goals]
            )
            try:
                return fn(episode, on_step=RerunHook(logger))
            finally:
                logger.close()

        run.warm_up = fn.warm_up  # type: ignore[attr-defined]  # the one-time loads, as without recording
        return run


def recording_name(scene_id: str, episode_id: Any) -> str:
    """File stem of an episode's recording: scene and episode id, cleaned, cut and given a hash
    of both where needed (:func:`r2f.files.file_stem`), so that one id in two scenes, ``a/b``
    and ``a_b``, or a 5000-character id each get a file of their own."""
    from r2f.files import file_stem

    return file_stem(scene_id, str(episode_id))
