"""The agent's world model: perception and mapping, updated once per step.

Everything a policy may read lives here: the dense feature map of the current
frame, the log-odds occupancy map, frontier regions with stable ids, the
Semantic Ray Frontiers memory, the goal detector's state and (for the
VLFM-style baseline) a 2D value map. Nothing here reads simulator ground
truth; the ``label`` encoder's use of the rendered semantic image is the
encoder's business (see :mod:`r2f.perception.label`).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.mapping.config import MappingConfig
from r2f.mapping.frontiers import FrontierExtractor
from r2f.mapping.occupancy import OccupancyMap, VoxelClass
from r2f.mapping.ray_frontiers import RayFrontierConfig, RegionScores, SemanticRayFrontiers
from r2f.mapping.regions import FrontierRegions
from r2f.perception.base import DenseEncoder
from r2f.perception.room_classifier import RoomClassifierConfig, ZeroShotRoomClassifier
from r2f.types import FeatureMap, Observation
from r2f.world.detector import Detection, DetectorConfig, GoalDetector
from r2f.world.value_map import ValueMap, ValueMapConfig

log = logging.getLogger(__name__)


@dataclass
class WorldConfig(Checked):
    """Settings of the per-step perception and mapping pipeline."""

    n_map: int = ranged(5, ge=1, le=10**6)
    """Frontier extraction and region synchronisation period in steps (paper: N_map = 5)."""
    mapping: MappingConfig = field(default_factory=MappingConfig)
    """Occupancy, frontier and region settings."""
    ray_frontiers: RayFrontierConfig = field(default_factory=RayFrontierConfig)
    """Semantic Ray Frontier settings."""
    detector: DetectorConfig = field(default_factory=DetectorConfig)
    """Dense goal detector settings (its threshold is ``detector_tau_g``)."""
    detector_tau_g: float | None = ranged(None, ge=-1.0, le=1.0)
    """Detection threshold; None takes the encoder's calibrated ``tau_g`` (0.14 is a SigLIP value)."""
    value_map: ValueMapConfig = field(default_factory=ValueMapConfig)
    """Value-map settings (only used by the ``value-map`` baseline)."""
    glimpse_evidence: bool = False
    """Semantic Ray Frontiers count as evidence only where a ray scored at least the encoder's
    goal threshold ``tau_g`` (the one the detector uses): a glimpse of the target itself beyond
    the depth range, not something merely like it. Needs ``ray_frontiers.pooling="max"`` and no
    canonical phrases (raw similarities); sets the ray frontiers' ``min_score``."""
    room_classifier: RoomClassifierConfig = field(default_factory=RoomClassifierConfig)
    """The zero-shot room-type channel for encoders without their own (read only when the world
    model is asked for a room channel, i.e. with R2F's room prior; the ``label`` encoder has its
    own channel from the scene's annotations)."""
    canonical_phrases: tuple[str, ...] = ()
    """Region scores as relevancy against these phrases (:meth:`SemanticRayFrontiers.scores`);
    empty = the paper's plain cosine similarity (the default: structure phrases lowered R2F's
    SPL with the label encoder; benchmarks/RESULTS.md, "Tried and not adopted")."""

    def check(self) -> None:
        rays = self.ray_frontiers
        if self.glimpse_evidence and (
            rays.pooling != "max" or self.canonical_phrases or rays.min_score is not None
        ):
            raise ValueError(
                "glimpse_evidence needs ray_frontiers.pooling='max', no canonical_phrases and no "
                "ray_frontiers.min_score (it compares raw ray similarities with the encoder's tau_g)"
            )


@dataclass
class StepTimings:
    """Wall time (s) of the phases of the last step."""

    encode: float = 0.0
    integrate: float = 0.0
    frontiers: float = 0.0
    ray_frontiers: float = 0.0
    detect: float = 0.0
    value_map: float = 0.0


class WorldModel:
    """Perception + mapping state of one episode (see module docstring)."""

    def __init__(
        self,
        config: WorldConfig,
        encoder: DenseEncoder,
        *,
        use_value_map: bool = False,
        room_channel: bool = False,
    ) -> None:
        self.config = config
        self.encoder = encoder
        self.use_value_map = use_value_map
        self.room_channel = room_channel
        """Feature maps carry a room-type channel: the encoder's own, else a zero-shot one."""
        self._room_classifier: ZeroShotRoomClassifier | None = None
        self.timings = StepTimings()
        self.query = ""
        self.query_forms: list[str] = []
        self.query_embedding = np.zeros((1, encoder.dim), dtype=np.float32)
        self.canonical_embedding: NDArray[np.float32] | None = None
        self.floor_y = 0.0
        self.steps = 0
        self.features: FeatureMap | None = None
        self.detection: Detection | None = None
        self.regions_changed = False
        self._reset_state()

    def _reset_state(self) -> None:
        cfg = self.config
        self.occupancy = OccupancyMap(cfg.mapping.occupancy)
        self.frontier_extractor = FrontierExtractor(cfg.mapping.frontier)
        self.regions = FrontierRegions(cfg.mapping.region, voxel_size=cfg.mapping.occupancy.voxel_size)
        tau_g = cfg.detector_tau_g if cfg.detector_tau_g is not None else self.encoder.thresholds.tau_g
        rays = cfg.ray_frontiers
        if cfg.glimpse_evidence:
            # min_score is exclusive; tau_g is the detector's inclusive threshold.
            rays = dataclasses.replace(rays, min_score=float(np.nextafter(tau_g, -np.inf)))
        if rays.relevancy == "auto":
            text_space = self.encoder.image_features_are_text
            rays = dataclasses.replace(rays, relevancy="query" if text_space else "ray")
        self.ray_frontiers = SemanticRayFrontiers(rays)
        self.detector = GoalDetector(cfg.detector, tau_g=tau_g)
        self.value_map = ValueMap(cfg.value_map) if self.use_value_map else None
        self.frontier_points = np.zeros((0, 3))

    def reset(self, query: str | Sequence[str], first_obs: Observation) -> None:
        """Start a new episode for ``query`` (a target phrase, or several forms of it, the best of
        which scores; :mod:`r2f.language.targets`), with the agent standing at ``first_obs``."""
        forms = [query] if isinstance(query, str) else list(query)
        if not forms:
            raise ValueError("a query needs at least one form")
        self.query = forms[0]
        self.query_forms = forms
        self.query_embedding = self.encoder.encode_text(forms)  # (K, D)
        phrases = list(self.config.canonical_phrases)
        self.canonical_embedding = self.encoder.encode_text(phrases) if phrases else None
        self.floor_y = float(first_obs.agent_position[1])
        self.steps = 0
        self.features = None
        self.detection = None
        self._reset_state()
        self.ray_frontiers.set_query(self.query_embedding, self.canonical_embedding)

    # -- per step ---------------------------------------------------------
    def update(self, obs: Observation) -> None:
        """Integrate one frame: encode, map, (every N_map steps) frontiers, ray frontiers, detect."""
        obs.validate()
        t = self.timings
        t0 = time.perf_counter()
        self.features = self.encoder.encode_image(obs)
        if self.room_channel and self.features.room_ids is None:
            if self._room_classifier is None:
                self._room_classifier = ZeroShotRoomClassifier(
                    self.encoder.encode_text, self.config.room_classifier
                )
            self.features = self._room_classifier.add_channel(self.features)
        t1 = time.perf_counter()
        self.occupancy.integrate(obs.depth, obs.intrinsics, obs.pose)
        t2 = time.perf_counter()
        self.regions_changed = False
        if self.steps % self.config.n_map == 0:
            self.recompute_frontiers()
        t3 = time.perf_counter()
        self.ray_frontiers.accumulate(obs, self.features, self.regions.ids(), self.regions.centroids())
        t4 = time.perf_counter()
        self.detection = self.detector.update(obs, self.features, self.query_embedding)
        t5 = time.perf_counter()
        if self.value_map is not None:
            self.value_map.update(obs, self.features, self.query_embedding)
        t6 = time.perf_counter()
        t.encode, t.integrate, t.frontiers = t1 - t0, t2 - t1, t3 - t2
        t.ray_frontiers, t.detect, t.value_map = t4 - t3, t5 - t4, t6 - t5
        self.steps += 1

    def recompute_frontiers(self) -> None:
        """Extract frontier voxels, re-cluster regions and carry ray-frontier memory across."""
        self.frontier_points = self.frontier_extractor.update(self.occupancy, self.floor_y)
        update = self.regions.update(self.frontier_points)
        # Regions that vanished into another one hand their semantic memory over.
        merged = {old: new for old, new in update.id_map.items() if new >= 0 and new != old}
        self.ray_frontiers.sync(self.regions.ids(), self.regions.centroids(), merged_into=merged)
        self.regions_changed = True

    # -- queries for policies ---------------------------------------------
    def region_scores(self) -> RegionScores:
        """Semantic Ray Frontier scores of the current regions for the episode's query."""
        return self.ray_frontiers.scores(self.query_embedding, self.canonical_embedding)

    def occupied_at(self, points: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether the occupancy map holds an occupied voxel at each world point (N, 3): (N,)."""
        return np.asarray(self.occupancy.classify(points) == VoxelClass.OCCUPIED)

    def region_ids(self) -> NDArray[np.int64]:
        """Ids (M,) of the current valid frontier regions."""
        return self.regions.ids()

    def region_centroids(self) -> NDArray[np.float64]:
        """Centroids (M, 3) of the current valid frontier regions, in ``region_ids`` order."""
        return self.regions.centroids()

    def region_voxels(self) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
        """Member voxels of the current valid regions: points (N, 3) and, for each, the index
        (N,) of its region in :meth:`region_ids` order."""
        regions = self.regions.regions
        if not regions:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
        points = np.concatenate([r.voxels for r in regions]).reshape(-1, 3)
        owners = np.repeat(np.arange(len(regions), dtype=np.int64), [len(r.voxels) for r in regions])
        return points, owners

    def mark_visited(self, point: NDArray[np.float64]) -> None:
        """Record a reached exploration goal (3,): regions within the visited filter of it are
        no longer novel. Only reached goals count; recording every step would also drop the
        frontiers of doorways the agent merely walked past."""
        self.regions.record_position(point)

    @property
    def invalidation_radius(self) -> float:
        """Radius (m) around a reached goal whose frontier regions are invalidated (paper: 1.0 m)."""
        return self.config.mapping.region.invalidation_radius

    def invalidate_near(self, point: NDArray[np.float64], radius: float | None = None) -> None:
        """Invalidate frontier regions within ``radius`` (default :attr:`invalidation_radius`) of
        ``point`` (3,) (reached or unreachable goals)."""
        self.regions.invalidate_near(point, radius)
        self.ray_frontiers.sync(self.regions.ids(), self.regions.centroids())

    def navigability_grid(self) -> tuple[NDArray[np.uint8], NDArray[np.float64], float, float]:
        """2D grid of the own map for the ``map`` planner: (classes, origin_xz, resolution, floor_y)."""
        grid = self.occupancy.navigability_2d(self.floor_y)
        return grid.grid.astype(np.uint8), grid.origin, grid.resolution, self.floor_y

    def floor_frontier_points(self, max_points: int) -> NDArray[np.float64]:
        """Classic 2D (Yamauchi) frontier cells of the navigability grid, as floor points (K, 3).

        Free cells with an unknown 4-neighbour, subsampled evenly to at most ``max_points``.
        A fallback for when no 3D frontier region qualifies (the paper's k_u = 3 unknown
        6-neighbours rejects flat free/unknown boundaries, e.g. behind a turning corridor).
        """
        classes, origin, res, floor_y = self.navigability_grid()
        free = classes == VoxelClass.FREE
        unknown = np.pad(classes == VoxelClass.UNKNOWN, 1, constant_values=True)
        border = unknown[:-2, 1:-1] | unknown[2:, 1:-1] | unknown[1:-1, :-2] | unknown[1:-1, 2:]
        cells = np.argwhere(free & border)
        if len(cells) > max_points:
            cells = cells[np.linspace(0, len(cells) - 1, max_points).astype(np.int64)]
        xz = origin + (cells + 0.5) * res
        return np.stack([xz[:, 0], np.full(len(xz), floor_y), xz[:, 1]], axis=1)
