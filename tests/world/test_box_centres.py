"""box_centres: where a box-shaped object's centre may lie, from the part of it the camera saw."""

from __future__ import annotations

import math

import numpy as np
import pytest

from r2f.world.footprint_prior import FootprintPrior
from r2f.world.target import box_centres, footprint_prior_centre

BED = FootprintPrior(2.08, 1.25, 1.86, 200, long_high=2.42, short_high=1.79)
"""A bed's footprint statistics as the shipped table has them (m)."""


def rotate(xz: np.ndarray, yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    return np.asarray(xz, float) @ np.array([[c, s], [-s, c]])


def lift(xz: np.ndarray, heights: tuple[float, float] = (0.1, 0.6)) -> np.ndarray:
    """Points (N * 4, 3) above the floor points (N, 2)."""
    return np.array([[x, y, z] for x, z in xz for y in np.linspace(*heights, 4)])


def corner_faces(long_seen: float, short_seen: float) -> np.ndarray:
    """The two faces (object frame, corner at the origin) that meet at the corner nearest the
    camera: ``long_seen`` m of the long side along +u, ``short_seen`` m of the short one along +v."""
    along = np.stack([np.linspace(0.0, long_seen, 40), np.zeros(40)], axis=1)
    across = np.stack([np.zeros(20), np.linspace(0.0, short_seen, 20)], axis=1)
    return np.vstack([along, across])


@pytest.mark.parametrize("yaw", [0.0, 30.0, 55.0])
def test_an_obliquely_seen_bed_has_its_centre_among_the_box_centres(yaw: float) -> None:
    """A bed as large as the table's high sides, seen from beyond its corner: 1.0 m of its long
    side and 0.6 m of its short side visible. One box centre is the true centre; the view-axis
    prior (the hidden depth laid along the view) misses it by more than 0.4 m."""
    offset = np.array([3.0, -2.0])
    seen = corner_faces(1.0, 0.6)
    points = lift(rotate(seen, yaw) + offset)
    camera_xz = rotate(np.array([[-1.5, -1.0]]), yaw)[0] + offset
    camera = np.array([camera_xz[0], 1.2, camera_xz[1]])
    true_centre = rotate(np.array([[2.42 / 2.0, 1.79 / 2.0]]), yaw)[0] + offset

    centres = box_centres(points, camera, 2.0, BED)
    assert centres.shape[1] == 3 and 1 <= len(centres) <= 2
    error = np.linalg.norm(centres[:, [0, 2]] - true_centre, axis=1).min()
    assert error < 0.1
    view = footprint_prior_centre(points, camera, 2.0, BED)
    assert view is not None and float(np.linalg.norm(view[[0, 2]] - true_centre)) > 0.4


@pytest.mark.parametrize("yaw", [0.0, 17.0, 40.0, 71.0])
def test_the_axes_are_the_least_perimeter_rectangles_against_a_fine_search(yaw: float) -> None:
    """Two faces meeting at a corner: an exhaustive 0.1-degree search for the least-perimeter
    rectangle finds the object's yaw, and the box centres (angles every 2 degrees) put one
    centre within 0.12 m of the true one. Least area would not: the rectangle along the faces'
    diagonal is hardly larger."""
    rng = np.random.default_rng(0)
    seen = corner_faces(1.4, 0.9) + rng.normal(0.0, 0.01, (60, 2))
    xz = rotate(seen, yaw)
    best, best_sum = 0.0, math.inf
    for a in np.arange(0.0, 90.0, 0.1):
        t = math.radians(a)
        u, v = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
        ext = [np.subtract(*np.percentile(xz @ w, [98.0, 2.0])) for w in (u, v)]
        if ext[0] + ext[1] < best_sum:
            best, best_sum = a, ext[0] + ext[1]
    assert min(abs(best - yaw % 90.0), 90.0 - abs(best - yaw % 90.0)) < 1.0  # the reference finds the yaw
    camera_xz = rotate(np.array([[-1.0, -1.0]]), yaw)[0]
    centres = box_centres(lift(xz), np.array([camera_xz[0], 1.2, camera_xz[1]]), 2.0, BED)
    true_centre = rotate(np.array([[1.21, 0.895]]), yaw)[0]
    assert np.linalg.norm(centres[:, [0, 2]] - true_centre, axis=1).min() < 0.12


def test_a_bed_seen_square_on_from_its_foot_runs_away_from_the_camera() -> None:
    """The foot face (1.4 m wide, along x at z = 0) seen from z = 3: nothing hidden across it,
    the rest of either side behind it along -z: centres at z = -1.79/2 and -2.42/2, x = 0."""
    foot = np.stack([np.linspace(-0.7, 0.7, 30), np.zeros(30)], axis=1)
    centres = box_centres(lift(foot), np.array([0.0, 1.2, 3.0]), 2.0, BED)
    assert np.allclose(np.sort(centres[:, 2]), [-2.42 / 2.0, -1.79 / 2.0], atol=0.03)
    assert np.allclose(centres[:, 0], 0.0, atol=0.03)
    assert np.allclose(centres[:, 1], 0.35, atol=0.01)  # the points' median height


def test_a_face_longer_than_the_tables_side_hides_nothing_along_it() -> None:
    """A 2.8 m face (a bed with a nightstand joined) fits neither way; the nearer way lays the
    long side along it: nothing hidden along it, the short side's rest behind it."""
    face = np.stack([np.linspace(-1.4, 1.4, 50), np.zeros(50)], axis=1)
    centres = box_centres(lift(face), np.array([0.0, 1.2, 3.0]), 2.0, BED)
    assert len(centres) == 1
    assert np.allclose(centres[0, [0, 2]], [0.0, -1.79 / 2.0], atol=0.03)


def test_a_sofa_seen_along_its_front_is_not_also_taken_end_on() -> None:
    """1.9 m of a sofa's front is longer than the table's short side (1.2 m) plus the slack: the
    only centre lies the short side's rest behind the front, not the long side's."""
    sofa = FootprintPrior(2.15, 0.95, 1.55, 89, long_high=2.7, short_high=1.21)
    front = np.stack([np.linspace(-0.95, 0.95, 40), np.zeros(40)], axis=1)
    centres = box_centres(lift(front), np.array([0.2, 1.2, 2.5]), 2.0, sofa)
    assert len(centres) == 1
    assert centres[0, 2] == pytest.approx(-1.21 / 2.0, abs=0.03)
    assert centres[0, 0] == pytest.approx(0.0, abs=0.03)


def test_no_points_is_refused() -> None:
    with pytest.raises(ValueError, match="at least one point"):
        box_centres(np.zeros((0, 3)), np.zeros(3), 2.0, BED)
