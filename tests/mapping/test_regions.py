"""Frontier regions: single linkage against brute force; identity, invalidation, visited filter."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.mapping.config import RegionConfig
from r2f.mapping.regions import FrontierRegions, single_linkage


def brute_single_linkage(p: np.ndarray, r: float) -> list[frozenset]:
    n = len(p)
    parent = list(range(n))

    def find(a: int) -> int:
        while parent[a] != a:
            a = parent[a]
        return a

    for i in range(n):
        for j in range(i + 1, n):
            if float(np.sum((p[i] - p[j]) ** 2)) <= r * r:
                parent[find(i)] = find(j)
    groups: dict = {}
    for i in range(n):
        groups.setdefault(find(i), set()).add(i)
    return sorted(frozenset(g) for g in groups.values())


def partition(labels: np.ndarray) -> list[frozenset]:
    return sorted(frozenset(np.flatnonzero(labels == k).tolist()) for k in np.unique(labels))


@pytest.mark.parametrize("seed", range(5))
def test_single_linkage_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-4, 4, size=(6, 3))
    pts = np.concatenate([c + rng.normal(scale=0.4, size=(40, 3)) for c in centres])
    pts = np.round(pts / 0.1) * 0.1 + 0.05  # voxel centres, as frontier points are
    for r in (0.25, 0.8, 1.3):
        labels = single_linkage(pts, r)
        assert partition(labels) == sorted(brute_single_linkage(pts, r))
        # Labels numbered by first appearance.
        first = [labels[np.flatnonzero(labels == k)[0]] for k in range(labels.max() + 1)]
        assert first == sorted(first)


def test_single_linkage_exact_radius_links():
    pts = np.array([[0.0, 0.0, 0.0], [0.8, 0.0, 0.0], [1.6 + 1e-6, 0.0, 0.0]])
    assert partition(single_linkage(pts, 0.8)) == [frozenset({0, 1}), frozenset({2})]
    assert len(single_linkage(np.zeros((0, 3)), 0.8)) == 0


def blob(centre, n=30, seed=0, spread=0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    g = np.round((np.asarray(centre) + rng.uniform(-spread, spread, size=(n, 3))) / 0.1) * 0.1 + 0.05
    return np.unique(g, axis=0)


def test_identities_survive_an_unchanged_recomputation():
    fr = FrontierRegions()
    pts = np.concatenate([blob([0, 1, 0], seed=1), blob([5, 1, 0], seed=2), blob([0, 1, 6], seed=3)])
    u1 = fr.update(pts)
    assert len(u1.regions) == 3 and u1.created == [0, 1, 2]
    rng = np.random.default_rng(0)
    u2 = fr.update(pts[rng.permutation(len(pts))])  # order must not matter
    np.testing.assert_array_equal(u2.ids(), u1.ids())
    np.testing.assert_allclose(u2.centroids(), u1.centroids())
    assert u2.id_map == {0: 0, 1: 1, 2: 2} and u2.created == [] and u2.removed == []
    np.testing.assert_array_equal(fr.ids(), u1.ids())
    assert fr.centroids().shape == (3, 3) and fr.ids().dtype == np.int64
    for g in u2.regions:
        assert g.size == len(g.voxels)
        np.testing.assert_allclose(g.centroid, g.voxels.mean(axis=0))


def test_growing_region_keeps_id_and_new_region_gets_fresh_id():
    fr = FrontierRegions()
    a = blob([0, 1, 0], seed=1)
    fr.update(a)
    grown = np.concatenate([a, a[:10] + np.array([0.0, 0.0, 0.3])])
    u = fr.update(np.concatenate([grown, blob([6, 1, 0], seed=4)]))
    assert sorted(u.ids().tolist()) == [0, 1] and u.created == [1]
    assert u.id_map == {0: 0}


def test_merge_keeps_the_larger_overlap_and_maps_the_other_id():
    fr = FrontierRegions()
    big = blob([0, 1, 0], n=60, seed=1, spread=0.5)
    small = blob([2.0, 1, 0], n=15, seed=2, spread=0.2)
    u1 = fr.update(np.concatenate([big, small]))
    ids = {tuple(np.round(g.centroid[:1])): g.id for g in u1.regions}
    big_id, small_id = ids[(0.0,)], ids[(2.0,)]
    bridge = np.array([[x, 1.05, 0.05] for x in np.arange(0.45, 1.9, 0.1)])
    u2 = fr.update(np.concatenate([big, small, bridge]))
    assert len(u2.regions) == 1 and u2.regions[0].id == big_id
    assert u2.id_map == {big_id: big_id, small_id: big_id}
    assert u2.removed == [small_id]


def test_split_largest_overlap_inherits_and_ties_go_to_older_id():
    fr = FrontierRegions()
    left = np.array([[x, 1.05, 0.05] for x in np.arange(0.05, 1.0, 0.1)])  # 10 voxels
    right = left + np.array([3.0, 0.0, 0.0])
    bridge = np.array([[x, 1.05, 0.05] for x in np.arange(1.05, 3.0, 0.1)])
    fr.update(np.concatenate([left, bridge, right[:4]]))  # one region, id 0
    u = fr.update(np.concatenate([left, right[:4]]))  # split: left has the larger overlap
    byx = {("left" if g.centroid[0] < 2.0 else "right"): g.id for g in u.regions}
    assert byx == {"left": 0, "right": 1} and u.created == [1]
    # Tie: a new region overlapping ids 0 and 1 equally inherits the older id 0.
    fr2 = FrontierRegions()
    a = np.array([[x, 1.05, 0.05] for x in np.arange(0.05, 0.5, 0.1)])
    b = a + np.array([2.0, 0.0, 0.0])
    fr2.update(np.concatenate([a, b]))
    joined = np.concatenate([a, b, np.array([[x, 1.05, 0.05] for x in np.arange(0.55, 2.0, 0.1)])])
    u2 = fr2.update(joined)
    assert u2.ids().tolist() == [0] and u2.id_map == {0: 0, 1: 0}


def test_an_old_id_goes_to_one_new_region_only():
    fr = FrontierRegions()
    line = np.array([[x, 1.05, 0.05] for x in np.arange(0.05, 7.0, 0.1)])
    assert len(line) == 70
    fr.update(line)
    # Cut into three pieces of 20, 25 and 7 voxels (gaps of 1.0 m): the 25-voxel piece keeps id 0,
    # the others get fresh ids in the order of their smallest voxel.
    u = fr.update(np.concatenate([line[:20], line[29:54], line[63:]]))
    sizes = {g.id: g.size for g in u.regions}
    assert sizes == {0: 25, 1: 20, 2: 7}
    assert u.created == [1, 2] and u.id_map == {0: 0}


def test_invalidate_near_drops_region_and_suppresses_its_voxels():
    fr = FrontierRegions()
    a, b = blob([0, 1, 0], seed=1), blob([5, 1, 0], seed=2)
    fr.update(np.concatenate([a, b]))
    gone = fr.invalidate_near([0.0, 0.0, 0.0])  # planar distance: the height does not matter
    assert gone == [0]
    assert fr.ids().tolist() == [1]
    u = fr.update(np.concatenate([a, b]))
    assert u.ids().tolist() == [1]
    assert all(np.hypot(v[:, 0], v[:, 2]).min() > 1.0 for v in (g.voxels for g in u.regions))
    # Points just outside the radius come back as a fresh region.
    ring = np.array([[1.25, 1.05, 0.05], [1.35, 1.05, 0.05]])
    u = fr.update(np.concatenate([a, b, ring]))
    assert sorted(u.ids().tolist()) == [1, 2]


def test_visited_filter_drops_regions_near_recorded_positions():
    fr = FrontierRegions(RegionConfig(visited_filter=2.0))
    a, b = blob([0, 1, 0], seed=1), blob([5, 1, 0], seed=2)
    u = fr.update(np.concatenate([a, b]), agent_position=[0.5, 0.0, 0.5])
    assert u.ids().tolist() == [1]
    fr.record_position([0.52, 0.0, 0.5])  # closer than visited_spacing: not recorded
    assert len(fr.visited_positions) == 1
    # The filtered region keeps its identity internally.
    fr.config.visited_filter = 0.0
    u = fr.update(np.concatenate([a, b]))
    assert u.ids().tolist() == [0, 1] and u.created == []


def test_bad_input_raises():
    fr = FrontierRegions()
    with pytest.raises(ValueError):
        fr.update(np.array([[np.nan, 0.0, 0.0]]))
    with pytest.raises(ValueError):
        fr.record_position([np.inf, 0, 0])
    with pytest.raises(ValueError):
        single_linkage(np.zeros((3, 3)), 0.0)
    assert len(fr.update(np.zeros((0, 3))).regions) == 0
