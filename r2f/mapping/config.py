"""Configuration of the geometric mapping stack: occupancy, frontier voxels, frontier regions.

Every threshold of :mod:`r2f.mapping` (except the ray-frontier module, which has
its own) lives here as a dataclass field whose default is the paper's value
(``paper/r2f-paper.tex``, Section III-C and IV-A). Where the paper gives no
number the docstring says where the default comes from.

Presets (:meth:`MappingConfig.preset`):

* ``paper``: the defaults.
* ``authors_code``: the authors' released code: frontier voxels need
  ``k_f = 2`` free neighbours, the height band is floor + [0.3, 1.5] m and
  frontier voxels are thinned to one point per 0.5 m cell before clustering.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

from r2f.checks import Checked, ranged


def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


MAX_BLOCK_SIZE = 64
"""Largest ``OccupancyConfig.block_size``: with block coordinates in [-2**20, 2**20)
(``r2f.mapping._kernels.CODE_BITS``) every voxel index fits the int32 the hit kernel
computes in, and a block (64**3 float32) stays at 1 MiB."""


@dataclass
class OccupancyConfig(Checked):
    """Log-odds voxel map and its inverse sensor model."""

    voxel_size: float = ranged(0.1, gt=0.0, le=10.0)
    """Voxel edge length (m). Paper: 0.1 m."""

    block_size: int = ranged(8, ge=1, le=MAX_BLOCK_SIZE)
    """Voxels per block edge (a power of two, at most ``MAX_BLOCK_SIZE``). The map
    allocates ``block_size**3`` voxel blocks on demand, so memory is bounded by observed
    space at this granularity."""

    r_max: float = ranged(3.5, gt=0.0, le=1000.0)
    """Depth sensor range (m). Out-of-range (``inf``) pixels carry free evidence along
    their ray up to this Euclidean range and no occupied evidence. Paper: 3.5 m."""

    max_integration_range: float | None = ranged(None, gt=0.0, le=1000.0)
    """Finite returns whose Euclidean range exceeds this (m) are truncated: free up to
    this range, no occupied evidence. ``None`` integrates every finite return (a
    simulator that writes ``inf`` beyond ``r_max`` never produces longer ones)."""

    log_odds_hit: float = ranged(_logit(0.7), gt=0.0, le=100.0)
    """Log-odds added to a voxel that contains a measured surface point. The paper
    gives no value; this is OctoMap's default hit probability 0.7."""

    log_odds_miss: float = ranged(_logit(0.4), ge=-100.0, lt=0.0)
    """Log-odds added to a voxel a ray passes through before its surface (negative).
    OctoMap's default miss probability 0.4."""

    log_odds_min: float = ranged(_logit(0.1192), ge=-1000.0, lt=0.0)
    """Lower clamp of the log-odds (OctoMap's default 0.1192 probability)."""

    log_odds_max: float = ranged(_logit(0.971), gt=0.0, le=1000.0)
    """Upper clamp of the log-odds (OctoMap's default 0.971 probability)."""

    tau_free: float = ranged(0.0, ge=-1000.0, le=1000.0)
    """A voxel is free when its log-odds is strictly below this. The paper names
    tau_free without a value; 0 (probability 0.5) is OctoMap's threshold."""

    tau_occ: float = ranged(0.0, ge=-1000.0, le=1000.0)
    """A voxel is occupied when its log-odds is strictly above this. Voxels with
    tau_free <= l <= tau_occ (in particular never-observed ones, l = 0) are unknown."""

    method: Literal["projective", "raycast"] = "projective"
    """Integration algorithm. ``projective``: every voxel of the camera frustum is
    projected into the depth image and compared with the pixel it lands on (free in
    front of the surface), and every pixel's surface point marks its voxel occupied;
    ``raycast``: 3D-DDA voxel traversal of every ``ray_stride``-th pixel's ray, as
    OctoMap does. Within one frame a voxel is updated once and occupied evidence wins."""

    hit_stride: int = ranged(1, ge=1, le=1024)
    """``projective``: only every ``hit_stride``-th pixel (in both directions) casts
    occupied evidence. 1 keeps every pixel (a 0.1 m voxel spans several pixels up to
    r_max, so larger strides can leave surface voxels without a hit)."""

    ray_stride: int = ranged(4, ge=1, le=1024)
    """``raycast``: traverse the rays of every ``ray_stride``-th pixel (in both
    directions). 4 at 640x480 is 4.4 cm pixel spacing at 3.5 m, under one voxel."""

    parallel: bool = False
    """``projective``: split the pixel rows and the frustum volume over numba's threads
    (``numba.get_num_threads()``; evaluation workers get ``cores // workers``). The map is
    the same either way. Off: on a loaded 2-core machine the threads were 30-37x slower than
    one (OpenMP barriers wait for a descheduled thread; benchmarks/RESULTS.md)."""

    def check(self) -> None:
        if self.block_size & (self.block_size - 1):
            raise ValueError(f"block_size must be a power of two, got {self.block_size}")
        if self.tau_free > self.tau_occ:
            raise ValueError("tau_free must not exceed tau_occ")


@dataclass
class FrontierConfig(Checked):
    """Frontier voxels: free voxels at the boundary to unknown space."""

    k_unknown: int = ranged(3, ge=0, le=6)
    """A frontier voxel has at least this many unknown 6-neighbours. Paper: k_u = 3."""

    k_free: int = ranged(1, ge=0, le=6)
    """A frontier voxel has at least this many free 6-neighbours. Paper: k_f = 1
    (authors' code: 2)."""

    band_min: float = ranged(0.3, ge=-100.0, le=100.0)
    """Lowest voxel-centre height (m above the floor) of a frontier voxel. The paper
    restricts frontiers to the agent's height band without numbers; the authors'
    code uses floor + 0.3 m."""

    band_max: float = ranged(1.5, ge=-100.0, le=100.0)
    """Highest voxel-centre height (m above the floor) of a frontier voxel (authors'
    code: floor + 1.5 m)."""

    downsample_cell: float | None = ranged(None, gt=0.0, le=100.0)
    """If set, frontier voxels are thinned to one voxel (the one with the smallest
    voxel index in lexicographic x, y, z order) per cubic cell of this size (m) before
    clustering. Paper: none; authors' code: 0.5 m."""

    def check(self) -> None:
        if self.band_min > self.band_max:
            raise ValueError("band_min must not exceed band_max")


@dataclass
class RegionConfig(Checked):
    """Frontier regions: clusters of frontier voxels with stable identities."""

    merge_radius: float = ranged(0.8, gt=0.0, le=100.0)
    """Single-linkage radius (m): frontier voxels closer than or at this distance are
    in the same region. Paper: 0.8 m."""

    min_region_size: int = ranged(1, ge=1, le=10**9)
    """Regions with fewer voxels are dropped (paper: none, so 1)."""

    invalidation_radius: float = ranged(1.0, ge=0.0, le=100.0)
    """Default radius (m) of :meth:`FrontierRegions.invalidate_near`: regions whose
    centroid lies within it become invalid and frontier voxels within it are
    suppressed from then on. Paper: 1.0 m."""

    visited_filter: float = ranged(2.0, ge=0.0, le=1000.0)
    """Regions whose centroid lies within this distance (m) of any recorded position
    are dropped. Paper: 2.0 m. 0 disables the filter. The agent records the places
    where it reached an exploration goal (:meth:`r2f.world.WorldModel.mark_visited`)."""

    planar_distances: bool = True
    """Invalidation and visited-filter distances are measured in the floor plane (XZ)
    when true (agent positions are floor points, region centroids lie in the height
    band), in 3D otherwise."""

    visited_spacing: float = ranged(0.1, ge=0.0, le=100.0)
    """A new agent position is recorded only if it is at least this far (m) from the
    last recorded one (bounds the visited list; far below the 2.0 m filter)."""



@dataclass
class MappingConfig(Checked):
    """All geometric-mapping thresholds (occupancy, frontier voxels, regions)."""

    occupancy: OccupancyConfig = field(default_factory=OccupancyConfig)
    frontier: FrontierConfig = field(default_factory=FrontierConfig)
    region: RegionConfig = field(default_factory=RegionConfig)

    @classmethod
    def preset(cls, name: str) -> MappingConfig:
        """``paper`` (the defaults) or ``authors_code`` (the authors' released code)."""
        if name == "paper":
            return cls()
        if name == "authors_code":
            return cls(frontier=FrontierConfig(k_free=2, band_min=0.3, band_max=1.5, downsample_cell=0.5))
        raise ValueError(f"unknown mapping preset {name!r}; choose 'paper' or 'authors_code'")

    @classmethod
    def authors_code(cls) -> MappingConfig:
        """The authors' released code values (see :meth:`preset`)."""
        return cls.preset("authors_code")

    def replace(self, **changes: object) -> MappingConfig:
        return dataclasses.replace(self, **changes)  # type: ignore[arg-type]
