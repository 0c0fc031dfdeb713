"""Observation.validate: depth sign check (one comparison pass; nan and +inf are legal)."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.geometry import camera_pose
from r2f.types import CameraIntrinsics, Observation


def _obs(depth: np.ndarray) -> Observation:
    intr = CameraIntrinsics.from_hfov(8, 6, 90.0)
    pose = camera_pose(np.zeros(3), 0.0, 1.25)
    return Observation(np.zeros((6, 8, 3), np.uint8), depth, pose, intr, pose[:3, 3], 0.0)


@pytest.mark.parametrize("value", [-np.inf, -1.0, -1e-6])
def test_negative_depth_is_refused(value: float) -> None:
    d = np.full((6, 8), 2.0, dtype=np.float32)
    d[0, 0] = np.nan
    d[3, 4] = value
    with pytest.raises(ValueError, match="negative"):
        _obs(d).validate()


@pytest.mark.parametrize("value", [np.nan, np.inf, 0.0])
def test_nan_inf_and_zero_depth_are_accepted(value: float) -> None:
    d = np.full((6, 8), 2.0, dtype=np.float32)
    d[3, 4] = value
    _obs(d).validate()
