"""Geometry helpers: agent/camera poses, quaternions, pixel rays, direction bins, path lengths.

All functions follow the conventions documented in :mod:`r2f.types`.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from r2f.types import CameraIntrinsics


def yaw_to_quaternion(yaw: float) -> NDArray[np.float64]:
    """Quaternion (x, y, z, w) of a rotation by ``yaw`` radians about +Y."""
    return np.array([0.0, math.sin(yaw / 2.0), 0.0, math.cos(yaw / 2.0)])


def quaternion_to_yaw(q: ArrayLike) -> float:
    """Yaw about +Y (radians) of a quaternion (x, y, z, w); tilt is ignored.

    Raises:
        ValueError: if the quaternion is not finite or has zero norm.
    """
    x, y, z, w = np.asarray(q, dtype=np.float64).reshape(4)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"invalid quaternion {q!r}")
    x, y, z, w = x / n, y / n, z / n, w / n
    # Forward (-Z) rotated by q, projected to the floor plane.
    fx = -(2.0 * (x * z + w * y))
    fz = -(1.0 - 2.0 * (x * x + y * y))
    return math.atan2(-fx, -fz)


def heading_vector(yaw: float) -> NDArray[np.float64]:
    """Unit forward direction (3,) in the floor plane for heading ``yaw``."""
    return np.array([-math.sin(yaw), 0.0, -math.cos(yaw)])


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def camera_pose(position: ArrayLike, yaw: float, height: float) -> NDArray[np.float64]:
    """Camera-to-world 4x4 (OpenCV axes) of a level camera ``height`` m above ``position``."""
    p = np.asarray(position, dtype=np.float64).reshape(3)
    forward = heading_vector(yaw)
    right = np.array([math.cos(yaw), 0.0, -math.sin(yaw)])
    down = np.array([0.0, -1.0, 0.0])
    t = np.eye(4)
    t[:3, 0] = right
    t[:3, 1] = down
    t[:3, 2] = forward
    t[:3, 3] = p + np.array([0.0, height, 0.0])
    return t


def pixel_rays_camera(intr: CameraIntrinsics) -> NDArray[np.float32]:
    """(H, W, 3) camera-frame ray directions with z = 1 for every pixel centre.

    Multiplying by a depth value (metres along the optical axis) gives the point.
    """
    u = np.arange(intr.width, dtype=np.float32)
    v = np.arange(intr.height, dtype=np.float32)
    uu, vv = np.meshgrid(u, v)
    x = (uu - intr.cx) / intr.fx
    y = (vv - intr.cy) / intr.fy
    return np.stack([x, y, np.ones_like(x)], axis=-1).astype(np.float32)


def world_directions(
    u: NDArray[np.floating], v: NDArray[np.floating], intr: CameraIntrinsics, pose: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Unit world-frame directions (N, 3) of the rays through pixels (u, v) (N,)."""
    d = np.stack(
        [(np.asarray(u) - intr.cx) / intr.fx, (np.asarray(v) - intr.cy) / intr.fy, np.ones(len(u))],
        axis=-1,
    )
    d = d @ pose[:3, :3].T
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def direction_bins(directions: NDArray[np.floating], bin_deg: float) -> NDArray[np.int64]:
    """Spherical direction bin index (N,) for unit world directions (N, 3).

    Azimuth theta = atan2(z, x) in [-pi, pi) and polar angle phi = acos(y) in
    [0, pi] (measured from +Y, up) are each cut into ``bin_deg`` bins; the index
    is ``i_theta * n_phi + i_phi``. See :func:`n_direction_bins` for the count.
    """
    step = math.radians(bin_deg)
    n_theta = math.ceil(2.0 * math.pi / step - 1e-9)
    n_phi = math.ceil(math.pi / step - 1e-9)
    d = np.asarray(directions, dtype=np.float64)
    theta = np.arctan2(d[:, 2], d[:, 0]) + math.pi
    phi = np.arccos(np.clip(d[:, 1], -1.0, 1.0))
    it = np.minimum((theta / step).astype(np.int64), n_theta - 1)
    ip = np.minimum((phi / step).astype(np.int64), n_phi - 1)
    return it * n_phi + ip


def n_direction_bins(bin_deg: float) -> int:
    """Number of spherical bins produced by :func:`direction_bins`."""
    step = math.radians(bin_deg)
    return math.ceil(2.0 * math.pi / step - 1e-9) * math.ceil(math.pi / step - 1e-9)


def bin_center_direction(index: int, bin_deg: float) -> NDArray[np.float64]:
    """Unit direction (3,) at the centre of spherical bin ``index``."""
    step = math.radians(bin_deg)
    n_phi = math.ceil(math.pi / step - 1e-9)
    it, ip = divmod(int(index), n_phi)
    theta = (it + 0.5) * step - math.pi
    phi = min((ip + 0.5) * step, math.pi)
    s = math.sin(phi)
    return np.array([s * math.cos(theta), math.cos(phi), s * math.sin(theta)])


def planar_path_length(positions: ArrayLike) -> float:
    """Sum of planar (XZ) displacements (m) between consecutive ``positions`` (T, 3)."""
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
    if len(p) < 2:
        return 0.0
    d = np.diff(p[:, [0, 2]], axis=0)
    return float(np.sum(np.hypot(d[:, 0], d[:, 1])))
