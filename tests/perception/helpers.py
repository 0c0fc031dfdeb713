"""Observation builders for perception tests (no simulator)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from r2f.types import CameraIntrinsics, Observation


def make_obs(
    height: int = 96,
    width: int = 128,
    seed: int = 0,
    semantic: NDArray[np.int32] | None = None,
) -> Observation:
    """A posed frame with seeded random RGB, 2 m depth and an optional semantic image."""
    if semantic is not None:
        height, width = semantic.shape
    rng = np.random.default_rng(seed)
    return Observation(
        rgb=rng.integers(0, 256, (height, width, 3), dtype=np.uint8),
        depth=np.full((height, width), 2.0, np.float32),
        pose=np.eye(4),
        intrinsics=CameraIntrinsics.from_hfov(width, height, 79.0),
        agent_position=np.zeros(3),
        agent_yaw=0.0,
        semantic=semantic,
    )
