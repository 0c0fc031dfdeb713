"""Log-odds occupancy voxel map over an unbounded world (block-hashed, grown on demand).

The map is a pool of ``B**3`` voxel blocks (``B = OccupancyConfig.block_size``)
allocated the first time a measurement touches them, plus a sorted table of
block codes (16 bytes per block, binary-searched). Memory is therefore bounded by
observed space at block granularity, wherever in the world it lies.

Voxel ``(ix, iy, iz)`` spans ``[i * s, (i + 1) * s)`` on each world axis
(``s = voxel_size``); its centre is ``(i + 0.5) * s``. World frame Y up.

Inverse sensor model (one posed depth image, :meth:`OccupancyMap.integrate`):

* a pixel with finite depth ``d > 0`` marks the voxel holding its surface point
  occupied (``+log_odds_hit``) and the voxels in front of it along its ray free
  (``+log_odds_miss``);
* an ``inf`` pixel (no return within range) marks its ray free up to the
  Euclidean range ``r_max`` and nothing occupied;
* ``nan`` (and ``0``) pixels carry no evidence;
* within one frame each voxel is updated at most once and occupied evidence wins
  (as OctoMap does); log-odds are clamped to ``[log_odds_min, log_odds_max]``.

Two algorithms give this model (``OccupancyConfig.method``): ``projective``
(default, measured fastest: every voxel of the camera frustum is projected into
the image and is free when it lies in front of the pixel it lands on; every pixel
casts its hit) and ``raycast`` (3D-DDA traversal of every ``ray_stride``-th pixel).
"""

from __future__ import annotations

import enum
import logging
import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.mapping import _kernels as K
from r2f.mapping.config import OccupancyConfig
from r2f.types import CameraIntrinsics

log = logging.getLogger(__name__)

_FLOAT32 = np.dtype(np.float32)
_POSE_ORTHONORMAL_TOL = 1e-4
"""Largest |R^T R - I| entry of a pose's rotation accepted as orthonormal."""
_POSE_LAST_ROW_TOL = 1e-9
"""Largest deviation of a pose's last row from (0, 0, 0, 1) accepted."""


def _codes(bcoords: NDArray[np.int64]) -> NDArray[np.int64]:
    """Block codes (N,) of block coordinates (N, 3); ValueError outside the supported range."""
    if len(bcoords) and (bcoords.min() < -K.CODE_OFFSET or bcoords.max() >= K.CODE_OFFSET):
        raise ValueError("position too far from the origin for the block index (beyond +-2**20 blocks)")
    q = bcoords.astype(np.int64) + K.CODE_OFFSET
    return (q[:, 0] << (2 * K.CODE_BITS)) | (q[:, 1] << K.CODE_BITS) | q[:, 2]


class VoxelClass(enum.IntEnum):
    """Classes of :meth:`OccupancyMap.classify` and cells of :class:`NavigabilityGrid`."""

    UNKNOWN = 0
    FREE = 1
    OCCUPIED = 2


@dataclass
class NavigabilityGrid:
    """A 2D floor-plane navigability grid.

    Attributes:
        grid: (nx, nz) int8 of :class:`VoxelClass` values; ``grid[i, j]`` is the cell
            spanning x in ``[origin[0] + i * resolution, ... + resolution)`` and z in
            ``[origin[1] + j * resolution, ... + resolution)``. FREE: observed free in the
            band and nothing occupied; OCCUPIED: an obstacle in the band; UNKNOWN: neither.
        origin: (2,) float64 world (x, z) of the corner of cell (0, 0).
        resolution: cell size (m), the voxel size.
        floor_y: the floor height (m) the band was measured from.
    """

    grid: NDArray[np.int8]
    origin: NDArray[np.float64]
    resolution: float
    floor_y: float

    def world_to_cell(self, points: ArrayLike) -> NDArray[np.int64]:
        """Cell indices (N, 2) of world points (N, 3) (x, z used); may lie outside the grid."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return np.floor((p[:, [0, 2]] - self.origin) / self.resolution).astype(np.int64)

    def cell_to_world(self, cells: ArrayLike) -> NDArray[np.float64]:
        """World points (N, 3) at the centres of cells (N, 2), at ``floor_y``."""
        c = np.asarray(cells, dtype=np.float64).reshape(-1, 2)
        xz = self.origin + (c + 0.5) * self.resolution
        return np.stack([xz[:, 0], np.full(len(c), self.floor_y), xz[:, 1]], axis=-1)


class OccupancyMap:
    """Clamped log-odds voxel map (see the module docstring for the sensor model)."""

    _MAX_FRAME_VOXELS = 1 << 27  # scratch volume limit of one frame (128 MB of uint8)
    # A frame's scratch (its volume, one byte per voxel; per block an evidence flag and a
    # slot; the sensor model's row and column arrays) up to this many bytes reuses one
    # buffer kept by the map: a fresh array per frame costs page faults (~0.1 MB at 640x480
    # and 0.1 m), and any allocation above 1 kB can cost a glibc heap consolidation (see
    # K._hits_into). Larger ones, from unusually deep returns, are allocated for their frame.
    _KEEP_FRAME_VOXELS = 1 << 22

    def __init__(self, config: OccupancyConfig | None = None) -> None:
        self.config = config if config is not None else OccupancyConfig()
        self._shift = int(self.config.block_size).bit_length() - 1
        self._b3 = self.config.block_size**3
        self._corner_key: tuple[float, ...] | None = None
        self._corner_rays = np.zeros((4, 2))
        self._frame_buffer = np.zeros(0, dtype=np.uint8)
        # What integrate() checked and derived (_prepare_frame) for the intrinsics object and
        # config state it saw last.
        self._intrinsics: CameraIntrinsics | None = None
        self._config_state: dict[str, Any] = {}
        self._image_shape: tuple[int, int] | None = None
        self._frame_kernel: Any = K.integrate_frame
        self._frame_args: tuple[Any, ...] = ()
        self._free_range = 0.0
        self.clear()

    # ----------------------------------------------------------------- state
    def clear(self) -> None:
        """Forget everything (all voxels unknown)."""
        # The block table: the first n_blocks entries are the sorted block codes and the slot
        # of each; capacity as the pool's, so a frame's new blocks merge in place.
        self._codes = np.zeros(0, dtype=np.int64)
        self._cslots = np.zeros(0, dtype=np.int64)
        self._logodds = np.zeros((0, self._b3), dtype=np.float32)
        self._coords = np.zeros((0, 3), dtype=np.int64)
        self._stamp = np.zeros(0, dtype=np.int64)
        self._n = 0
        self.update_count = 0
        """Number of :meth:`integrate` calls that changed the map (the block stamps count it)."""
        self.epoch = getattr(self, "epoch", -1) + 1
        """Incremented by :meth:`clear`; consumers of :meth:`changed_blocks` re-read everything."""

    @property
    def voxel_size(self) -> float:
        return self.config.voxel_size

    @property
    def block_size(self) -> int:
        return self.config.block_size

    @property
    def n_blocks(self) -> int:
        """Number of allocated blocks."""
        return self._n

    def block_coords(self) -> NDArray[np.int64]:
        """(n_blocks, 3) block coordinates of the allocated blocks, in slot order."""
        return self._coords[: self.n_blocks]

    def block_log_odds(self) -> NDArray[np.float32]:
        """(n_blocks, B, B, B) log-odds of the allocated blocks (a view; do not modify)."""
        b = self.block_size
        return self._logodds[: self.n_blocks].reshape(-1, b, b, b)

    def changed_blocks(self, since: int) -> NDArray[np.int64]:
        """Slots of the blocks changed by the updates numbered above ``since`` (see ``update_count``)."""
        return np.flatnonzero(self._stamp[: self.n_blocks] > since)

    def block_slots(self, bcoords: ArrayLike) -> NDArray[np.int64]:
        """Pool slots (N,) of block coordinates (N, 3); -1 for blocks not allocated."""
        codes = _codes(np.asarray(bcoords, dtype=np.int64).reshape(-1, 3))
        out = np.full(len(codes), -1, dtype=np.int64)
        table = self._codes[: self._n]
        if len(table) and len(codes):
            pos = np.minimum(np.searchsorted(table, codes), len(table) - 1)
            hit = table[pos] == codes
            out[hit] = self._cslots[pos[hit]]
        return out

    def _allocate(self, bcoords: NDArray[np.int64]) -> NDArray[np.int64]:
        """Slots (N,) of blocks (N, 3), allocating the missing ones (N unique blocks)."""
        slots = self.block_slots(bcoords)
        miss = slots < 0
        if miss.any():
            slots[miss] = self._allocate_new(bcoords[miss])
        return slots

    def _allocate_new(self, bcoords: NDArray[np.int64]) -> NDArray[np.int64]:
        """Slots (N,) of new blocks (N, 3), none of them allocated yet, in the given order."""
        n_new = len(bcoords)
        self._reserve(n_new)
        first = self._n
        self._coords[first : first + n_new] = bcoords
        codes, cslots = K.merge_block_codes(
            self._codes[:first], self._cslots[:first], np.ascontiguousarray(bcoords, dtype=np.int64), first
        )
        self._codes[: first + n_new] = codes
        self._cslots[: first + n_new] = cslots
        self._n += n_new
        return np.arange(first, first + n_new, dtype=np.int64)

    def _reserve(self, n_new: int) -> None:
        """Grow the pool (by half, at least) when ``n_new`` more blocks would not fit."""
        cap = self._logodds.shape[0]
        if self._n + n_new > cap:
            self._grow_pool(max(self._n + n_new, int(cap * 1.5) + 64))

    def observed_voxel_count(self) -> int:
        """Number of voxels with any evidence (log-odds not exactly 0)."""
        return int(np.count_nonzero(self._logodds[: self.n_blocks]))

    @property
    def nbytes(self) -> int:
        """Bytes held by the map's arrays (allocated capacity included; the kept frame
        buffer of :meth:`integrate`, at most ``_KEEP_FRAME_VOXELS`` bytes, is scratch and not
        counted)."""
        return int(
            self._codes.nbytes
            + self._cslots.nbytes
            + self._logodds.nbytes
            + self._coords.nbytes
            + self._stamp.nbytes
        )

    # ------------------------------------------------------------ indexing
    def world_to_index(self, points: ArrayLike) -> NDArray[np.int64]:
        """Voxel indices (N, 3) int64 of world points (N, 3) (or (3,) -> (1, 3))."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        if not np.all(np.isfinite(p)):
            raise ValueError("world_to_index: points must be finite")
        return np.floor(p / self.voxel_size).astype(np.int64)

    def index_to_world(self, idx: ArrayLike) -> NDArray[np.float64]:
        """World points (N, 3) float64 at the centres of voxels ``idx`` (N, 3)."""
        i = np.asarray(idx, dtype=np.int64).reshape(-1, 3)
        return (i.astype(np.float64) + 0.5) * self.voxel_size

    def log_odds_at_index(self, idx: ArrayLike) -> NDArray[np.float32]:
        """Log-odds (N,) of voxel indices (N, 3); 0 for never-observed voxels."""
        i = np.ascontiguousarray(np.asarray(idx, dtype=np.int64).reshape(-1, 3))
        n = self._n
        return K.lookup(self._codes[:n], self._cslots[:n], self._logodds, self._shift, i)

    def log_odds(self, points: ArrayLike) -> NDArray[np.float32]:
        """Log-odds (N,) at world points (N, 3)."""
        return self.log_odds_at_index(self.world_to_index(points))

    def classify_log_odds(self, values: NDArray[np.floating[Any]]) -> NDArray[np.int8]:
        """:class:`VoxelClass` (int8) of log-odds values (any shape)."""
        c = self.config
        out = np.zeros(np.shape(values), dtype=np.int8)
        out[values < c.tau_free] = VoxelClass.FREE
        out[values > c.tau_occ] = VoxelClass.OCCUPIED
        return out

    def classify(self, points: ArrayLike) -> NDArray[np.int8]:
        """:class:`VoxelClass` (N,) int8 of the voxels holding world points (N, 3)."""
        return self.classify_log_odds(self.log_odds(points))

    def classify_index(self, idx: ArrayLike) -> NDArray[np.int8]:
        """:class:`VoxelClass` (N,) int8 of voxel indices (N, 3)."""
        return self.classify_log_odds(self.log_odds_at_index(idx))

    def observed_voxels(self) -> tuple[NDArray[np.int64], NDArray[np.float32]]:
        """All voxels with evidence: indices (N, 3) int64 and their log-odds (N,)."""
        n = self.n_blocks
        b = self.block_size
        lo = self._logodds[:n]
        slot, loc = np.nonzero(lo)
        lx, rem = np.divmod(loc, b * b)
        ly, lz = np.divmod(rem, b)
        idx = self._coords[slot] * b + np.stack([lx, ly, lz], axis=-1)
        return idx.astype(np.int64), lo[slot, loc]

    def set_log_odds(self, idx: ArrayLike, values: ArrayLike) -> None:
        """Overwrite the log-odds of voxels ``idx`` (N, 3) with ``values`` (N,) (clamped).

        For tests, map loading and external edits; allocates blocks as needed and marks
        them changed (:meth:`changed_blocks`).
        """
        i = np.ascontiguousarray(np.asarray(idx, dtype=np.int64).reshape(-1, 3))
        v = np.asarray(values, dtype=np.float32).reshape(-1)
        if len(v) != len(i):
            raise ValueError(f"set_log_odds: {len(i)} indices but {len(v)} values")
        if not np.all(np.isfinite(v)):
            raise ValueError("set_log_odds: values must be finite")
        if len(i) == 0:
            return
        c = self.config
        _codes(i >> self._shift)  # range check before any change
        blocks, inv = np.unique(i >> self._shift, axis=0, return_inverse=True)
        slots = self._allocate(blocks)[inv.reshape(-1)]
        b = self.block_size
        loc = ((i[:, 0] & (b - 1)) * b + (i[:, 1] & (b - 1))) * b + (i[:, 2] & (b - 1))
        stamp_value = self.update_count + 1
        self._logodds[slots, loc] = np.clip(v, c.log_odds_min, c.log_odds_max).astype(np.float32)
        self._stamp[slots] = stamp_value
        self.update_count = stamp_value

    # --------------------------------------------------------- integration
    def integrate(self, depth: ArrayLike, intrinsics: CameraIntrinsics, pose: ArrayLike) -> int:
        """Fuse one posed depth image into the map.

        Args:
            depth: (H, W) z-depth in metres; ``inf`` = no return within range (free up
                to ``r_max``), ``nan`` or 0 = invalid (ignored).
            intrinsics: pinhole intrinsics of the H x W image.
            pose: (4, 4) camera-to-world transform, OpenCV camera axes.

        Returns:
            The number of voxel updates applied.

        Raises:
            ValueError: naming the problem (wrong shapes, zero-size image, non-finite or
                non-rigid pose, negative or ``-inf`` depth). The map is left untouched.
        """
        d = np.ascontiguousarray(depth)
        p = np.ascontiguousarray(pose, dtype=np.float64)
        c = self.config
        # Inputs are checked, and the kernel's constant arguments derived, once per intrinsics
        # object (frozen) and config state: after other work (OctoMap's insertion in the
        # benchmark, a render in a step) each Python operation here runs cold, ~5-10 us.
        if not (
            intrinsics is self._intrinsics and c.__dict__ == self._config_state and d.dtype == _FLOAT32
            and d.shape == self._image_shape and p.shape == (4, 4)
        ):
            d, p = self._prepare_frame(depth, intrinsics, pose)
        kernel, frame_args = self._frame_kernel, self._frame_args
        stamp_value = self.update_count + 1
        scratch = self._frame_buffer
        resume = False
        # Out-of-range rays reach z <= free_range; finite returns usually do too (a
        # simulator writes inf beyond r_max). If some land deeper, redo with the deepest.
        zmax = self._free_range
        deeper = False
        while True:
            outcome, value, n_new = kernel(
                d, p, zmax, scratch, resume, self._codes, self._cslots, self._coords, self._n,
                self._logodds, self._stamp, stamp_value, *frame_args,
            )
            if outcome == K.FRAME_OK:
                break
            if outcome == K.FRAME_NEEDS_SCRATCH:
                scratch = self._scratch(value)
            elif outcome == K.FRAME_POOL_FULL:
                self._reserve(n_new)  # nothing changed yet; the frame waits in scratch
                resume = True
            elif outcome == K.FRAME_RETURNS_OUTSIDE:
                if deeper:  # pragma: no cover - the second volume holds every return by construction
                    raise RuntimeError("occupancy map: returns outside the frame volume (bug)")
                free_range = self._free_range
                max_range = math.inf if c.max_integration_range is None else float(c.max_integration_range)
                dmax = float(K.scan_depth(d)[1])
                zmax = max(free_range, min(dmax, max_range)) * (1.0 + 1e-6) + c.voxel_size
                deeper = True
            else:
                raise ValueError(self._frame_error(outcome, value, zmax))
        self._n += n_new
        if value < 0:
            raise RuntimeError("occupancy map: a block with evidence had no slot (bug)")
        if value:  # no evidence: no update
            self.update_count = stamp_value
        return value

    def _prepare_frame(
        self, depth: ArrayLike, intr: CameraIntrinsics, pose: ArrayLike
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """:meth:`_checked_inputs`, then the kernel and its constant arguments for ``intr``
        and the config as it is now (kept for the next frames)."""
        d, p = self._checked_inputs(depth, intr, pose)
        c = self.config
        max_range = math.inf if c.max_integration_range is None else float(c.max_integration_range)
        free_range = min(c.r_max, max_range)
        kernel = K.integrate_frame
        if c.method == "projective":
            stride, method = int(c.hit_stride), K.METHOD_PROJECTIVE
            if c.parallel:  # the threaded kernel takes the number of chunks in method's place
                kernel, method = K.integrate_frame_threads, numba.get_num_threads()
        else:
            stride, method = int(c.ray_stride), K.METHOD_RAYCAST
        self._frame_kernel = kernel
        self._frame_args = (
            self._corner_rays_of(intr), float(intr.fx), float(intr.fy), float(intr.cx), float(intr.cy),
            float(c.voxel_size), float(free_range), float(max_range), stride, method, self._shift,
            _POSE_ORTHONORMAL_TOL, _POSE_LAST_ROW_TOL, self._MAX_FRAME_VOXELS,
            float(c.log_odds_hit), float(c.log_odds_miss), float(c.log_odds_min), float(c.log_odds_max),
        )
        self._free_range = free_range
        # The threaded kernel's chunk count follows numba.set_num_threads, so it is read for
        # every frame (an empty state never matches).
        self._config_state = {} if kernel is K.integrate_frame_threads else dict(c.__dict__)
        self._image_shape = (intr.height, intr.width)
        self._intrinsics = intr
        return np.ascontiguousarray(d), np.ascontiguousarray(p)

    @staticmethod
    def _frame_error(outcome: int, value: int, zmax: float) -> str:
        """The message of a bad-input outcome of :func:`K.integrate_frame`."""
        if outcome == K.FRAME_POSE_NOT_FINITE:
            return "pose contains non-finite values"
        if outcome == K.FRAME_POSE_NOT_RIGID:
            return "pose is not a rigid transform (rotation not orthonormal or bad last row)"
        if outcome == K.FRAME_BEYOND_CODE_RANGE:
            return "position too far from the origin for the block index (beyond +-2**20 blocks)"
        if outcome == K.FRAME_TOO_MANY_VOXELS:
            return (
                f"depth returns reach {zmax:.1f} m: the frame would span {value} voxels; "
                "set OccupancyConfig.max_integration_range to bound it"
            )
        if outcome == K.FRAME_NEGATIVE_DEPTH:
            return f"depth has {value} negative (or -inf) pixels; depth must be >= 0, inf or nan"
        raise RuntimeError(f"occupancy map: unknown frame outcome {outcome} (bug)")

    def _scratch(self, n_bytes: int) -> NDArray[np.uint8]:
        """A uint8 scratch buffer of at least ``n_bytes`` for one frame (K.integrate_frame):
        the kept buffer when it is small enough."""
        if n_bytes > self._KEEP_FRAME_VOXELS:
            return np.empty(n_bytes, dtype=np.uint8)
        if self._frame_buffer.size < n_bytes:
            self._frame_buffer = np.empty(min(2 * n_bytes, self._KEEP_FRAME_VOXELS), dtype=np.uint8)
        return self._frame_buffer

    def _checked_inputs(
        self, depth: ArrayLike, intr: CameraIntrinsics, pose: ArrayLike
    ) -> tuple[NDArray[np.float32], NDArray[np.float64]]:
        """Depth as float32 and pose as float64 after every check :meth:`integrate` does in
        Python, in this order (the pose's values are checked by the kernel)."""
        if not isinstance(intr, CameraIntrinsics):
            raise ValueError(f"intrinsics must be a CameraIntrinsics, got {type(intr).__name__}")
        d = np.asarray(depth)
        if d.ndim != 2:
            raise ValueError(f"depth must be an (H, W) image, got shape {d.shape}")
        if d.size == 0:
            raise ValueError(f"depth image is empty (shape {d.shape})")
        if d.shape != (intr.height, intr.width):
            raise ValueError(
                f"depth shape {d.shape} does not match intrinsics (H, W) = {(intr.height, intr.width)}"
            )
        if not np.issubdtype(d.dtype, np.floating):
            raise ValueError(f"depth must be floating point metres, got dtype {d.dtype}")
        focal = (intr.fx, intr.fy, intr.cx, intr.cy)
        if not all(math.isfinite(v) for v in focal) or intr.fx <= 0 or intr.fy <= 0:
            raise ValueError(f"intrinsics must be finite with positive focal lengths, got {intr}")
        p = np.asarray(pose, dtype=np.float64)
        if p.shape != (4, 4):
            raise ValueError(f"pose must be a 4x4 camera-to-world matrix, got shape {p.shape}")
        return np.ascontiguousarray(d, dtype=np.float32), p

    def _frustum_voxel_bounds(
        self, intr: CameraIntrinsics, rot: NDArray[np.float64], t: NDArray[np.float64], zmax: float
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Inclusive voxel-index AABB of the view frustum truncated at depth ``zmax``."""
        return K.frame_bounds(self._corner_rays_of(intr), rot, t, float(zmax), float(self.voxel_size))

    def _corner_rays_of(self, intr: CameraIntrinsics) -> NDArray[np.float64]:
        """(4, 2) camera x / z, y / z of the outer image corners (cached per intrinsics)."""
        key = (intr.width, intr.height, intr.fx, intr.fy, intr.cx, intr.cy)
        if self._corner_key != key:
            us = np.array([-0.5, intr.width - 0.5])
            vs = np.array([-0.5, intr.height - 0.5])
            uu, vv = np.meshgrid(us, vs)
            self._corner_rays = np.stack(
                [(uu.ravel() - intr.cx) / intr.fx, (vv.ravel() - intr.cy) / intr.fy], axis=-1
            )
            self._corner_key = key
        return self._corner_rays

    def _grow_pool(self, cap: int) -> None:
        n = self.n_blocks
        lo = np.zeros((cap, self._b3), dtype=np.float32)
        co = np.zeros((cap, 3), dtype=np.int64)
        st = np.zeros(cap, dtype=np.int64)
        codes = np.zeros(cap, dtype=np.int64)
        cslots = np.zeros(cap, dtype=np.int64)
        lo[:n] = self._logodds[:n]
        co[:n] = self._coords[:n]
        st[:n] = self._stamp[:n]
        codes[:n] = self._codes[:n]
        cslots[:n] = self._cslots[:n]
        self._logodds, self._coords, self._stamp = lo, co, st
        self._codes, self._cslots = codes, cslots
        log.debug("occupancy block pool capacity %d blocks", cap)

    def compact(self) -> None:
        """Trim the block pool's spare capacity to the allocated blocks and drop the kept
        frame buffer (frees memory)."""
        self._grow_pool(self.n_blocks)
        self._frame_buffer = np.zeros(0, dtype=np.uint8)

    # ----------------------------------------------------------- 2D views
    def band_index_range(self, floor_y: float, band: tuple[float, float]) -> tuple[int, int]:
        """Inclusive voxel y-index range whose centres lie in ``floor_y + [band[0], band[1]]``."""
        if not (math.isfinite(floor_y) and math.isfinite(band[0]) and math.isfinite(band[1])):
            raise ValueError("floor_y and band must be finite")
        if band[0] > band[1]:
            raise ValueError(f"band must be (low, high) with low <= high, got {band}")
        s = self.voxel_size
        eps = 1e-6
        lo = math.ceil((floor_y + band[0]) / s - 0.5 - eps)
        hi = math.floor((floor_y + band[1]) / s - 0.5 + eps)
        return lo, hi

    def navigability_2d(
        self,
        floor_y: float,
        band: tuple[float, float] = (0.1, 1.5),
        xz_bounds: tuple[float, float, float, float] | None = None,
    ) -> NavigabilityGrid:
        """Floor-plane grid (free / obstacle / unknown) for robots without a navmesh.

        A column of voxels (one XZ cell of ``voxel_size``) is OCCUPIED when any voxel
        whose centre lies in ``floor_y + [band[0], band[1]]`` is occupied, FREE when
        none is occupied and at least one is free, UNKNOWN otherwise. The grid covers
        the XZ extent of the allocated blocks, or only ``xz_bounds`` = (x_min, z_min,
        x_max, z_max) (m) when given (a window around the robot on a long trajectory).
        """
        iy_lo, iy_hi = self.band_index_range(floor_y, band)
        n = self.n_blocks
        b = self.block_size
        if n == 0:
            return NavigabilityGrid(np.zeros((0, 0), dtype=np.int8), np.zeros(2), self.voxel_size, floor_y)
        co = self._coords[:n]
        cmin = co.min(axis=0) * b
        cmax = (co.max(axis=0) + 1) * b
        if xz_bounds is not None:
            x0, z0, x1, z1 = (float(v) for v in xz_bounds)
            if not (all(math.isfinite(v) for v in (x0, z0, x1, z1)) and x0 < x1 and z0 < z1):
                raise ValueError(f"xz_bounds must be finite (x_min, z_min, x_max, z_max), got {xz_bounds}")
            s = self.voxel_size
            cmin = cmin.copy()
            cmax = cmax.copy()
            cmin[0], cmin[2] = math.floor(x0 / s), math.floor(z0 / s)
            cmax[0], cmax[2] = math.floor(x1 / s) + 1, math.floor(z1 / s) + 1
        nx = int(cmax[0] - cmin[0])
        nz = int(cmax[2] - cmin[2])
        c = self.config
        grid = K.navigability(
            n, self._coords, self._logodds, self._shift, iy_lo, iy_hi,
            np.float32(c.tau_free), np.float32(c.tau_occ), int(cmin[0]), int(cmin[2]), nx, nz,
        )
        origin = np.array([cmin[0], cmin[2]], dtype=np.float64) * self.voxel_size
        return NavigabilityGrid(grid, origin, self.voxel_size, float(floor_y))
