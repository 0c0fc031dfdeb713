"""The target's footprint grown with the own occupancy map (the last leg's ``grown-centre`` rule)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray

from r2f.mapping.config import OccupancyConfig
from r2f.mapping.occupancy import OccupancyMap, VoxelClass
from r2f.world.detector import Detection
from r2f.world.target import OccupiedAt, TargetConfig, TargetEstimate, map_footprint

VOXEL = 0.1


def house_map() -> OccupancyMap:
    """A real occupancy map with: a bed box x in [0, 2], z in [0, 2.4], 0-0.9 m; a wall behind its
    head (x in [-1, 3], z in [2.5, 2.6], 0-2.5 m); a wardrobe beside it (x in [2.1, 2.7], z in
    [0, 0.6], 0-2.0 m); the floor everywhere (y = 0)."""
    occ = OccupancyMap(OccupancyConfig(voxel_size=VOXEL))

    def box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> NDArray[np.float64]:
        axes = [np.arange(a + VOXEL / 2, b, VOXEL) for a, b in zip(lo, hi, strict=True)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)

    solid = np.vstack(
        [
            box((0.0, 0.0, 0.0), (2.0, 0.9, 2.4)),
            box((-1.0, 0.0, 2.5), (3.0, 2.5, 2.6)),
            box((2.1, 0.0, 0.0), (2.7, 2.0, 0.6)),
            box((-1.0, 0.0, -2.0), (3.0, 0.1, 2.5)),
        ]
    )
    occ.set_log_odds(occ.world_to_index(solid), np.full(len(solid), 2.0, dtype=np.float32))
    return occ


def occupied(occ: OccupancyMap) -> OccupiedAt:
    return lambda p: np.asarray(occ.classify(p) == VoxelClass.OCCUPIED)


def near_face_points() -> NDArray[np.float64]:
    """What the detector's points cover: the bed's top over its near 0.8 m only (z in [0, 0.8])."""
    x, z = np.meshgrid(np.linspace(0.05, 1.95, 20), np.linspace(0.05, 0.75, 8), indexing="ij")
    return np.stack([x.ravel(), np.full(x.size, 0.85), z.ravel()], axis=1)


def test_footprint_covers_the_bed_but_not_the_wall_the_wardrobe_or_the_floor() -> None:
    occ = house_map()
    pts = near_face_points()
    cells = map_footprint(pts, pts.mean(axis=0), occupied(occ), VOXEL, 3.0, 0.0, 0.2, 0.8)
    lo, hi = cells.min(axis=0), cells.max(axis=0)
    assert np.allclose(lo, [0.0, 0.0], atol=0.11) and np.allclose(hi, [2.0, 2.4], atol=0.11)
    # The floor around the bed, the wall behind it and the wardrobe beside it are not joined.
    assert not np.any(cells[:, 1] > 2.45)
    assert not np.any(cells[:, 0] > 2.05)
    # Brute force: every joined cell is a bed cell.
    in_x = (cells[:, 0] >= -0.06) & (cells[:, 0] <= 2.06)
    assert np.all(in_x & (cells[:, 1] >= -0.06) & (cells[:, 1] <= 2.46))


def near_face_detection(pts: NDArray[np.float64]) -> Detection:
    """A measured detection whose target points are ``pts``, seen from in front of the bed."""
    return Detection(
        score=0.95, consecutive=3, fired=True, goal_point=pts.mean(axis=0), pixel=(0.0, 0.0),
        patch=(0, 0), direction=np.array([0.0, 0.0, 1.0]), distance=1.0, depth_valid=True,
        camera_position=np.array([1.0, 1.25, -1.5]), target_points=pts, tau_g=0.7,
    )  # fmt: skip


def test_the_grown_footprint_centre_is_the_middle_of_the_bed() -> None:
    occ = house_map()
    pts = near_face_points()
    t = TargetEstimate(TargetConfig(cluster_radius=3.0))
    t.begin(pts.mean(axis=0), measured=True)
    t.refine(near_face_detection(pts))
    grown = t.footprint_centre(occupied(occ), 0.0)
    assert t.point is not None and grown is not None
    assert np.allclose(t.point[[0, 2]], [1.0, 0.4], atol=0.05)  # the middle of the seen part
    assert np.allclose(grown[[0, 2]], [1.0, 1.2], atol=0.1)  # the middle of the bed


def test_no_points_gives_no_footprint() -> None:
    occ = house_map()
    none = map_footprint(np.zeros((0, 3)), np.zeros(3), occupied(occ), VOXEL, 2.0, 0.0, 0.2, 0.8)
    assert none.shape == (0, 2)


def test_negative_footprint_heights_are_refused() -> None:
    for name in ("footprint_min_height", "footprint_clear_above"):
        with pytest.raises(ValueError, match=name):
            TargetConfig(**{name: -0.1})
