"""Semantic Ray Frontiers against brute-force per-ray references."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import ndimage

from r2f.geometry import camera_pose, direction_bins, world_directions
from r2f.mapping.ray_frontiers import (
    RayFrontierConfig,
    SemanticRayFrontiers,
    associate_rays,
    out_of_range_mask,
)
from r2f.types import CameraIntrinsics, FeatureMap, Observation


def _unit(a: np.ndarray) -> np.ndarray:
    return a / np.linalg.norm(a, axis=-1, keepdims=True)


def _obs(depth: np.ndarray, pose: np.ndarray, intr: CameraIntrinsics) -> Observation:
    h, w = depth.shape
    return Observation(np.zeros((h, w, 3), np.uint8), depth.astype(np.float32), pose, intr, pose[:3, 3], 0.0)


def _brute_associate(origin, dirs, cents, tau_perp, tau_r, w_perp=1.0, w_r=1.0):
    out, costs = [], []
    for d in dirs:
        best, best_c = -1, math.inf
        for m, c in enumerate(cents):
            v = c - origin
            along = float(d @ v)
            if along <= 0:
                continue
            perp = float(np.linalg.norm(v - along * d))
            r = float(np.linalg.norm(v))
            if perp > tau_perp or r > tau_r:
                continue
            cost = w_perp * perp / tau_perp + w_r * r / tau_r
            if cost < best_c:
                best, best_c = m, cost
        out.append(best)
        costs.append(best_c)
    return np.array(out), np.array(costs)


# ----------------------------------------------------------------------------- association


def test_association_constructed_geometry() -> None:
    o = np.zeros(3)
    d = np.array([[1.0, 0.0, 0.0]])
    cents = np.array(
        [
            [-5.0, 0.0, 0.0],  # 0: behind
            [3.0, 0.0, 1.2],  # 1: perpendicular 1.2 > 1.0
            [15.0, 0.0, 0.0],  # 2: radial 15 > 14
            [5.0, 0.5, 0.0],  # 3: ok, cost 0.5 + 5/14 = 0.857
            [2.0, 0.9, 0.0],  # 4: ok, cost 0.9 + 2.2/14 = 1.057
        ]
    )
    idx, cost = associate_rays(o, d, cents, 1.0, 14.0)
    assert idx.tolist() == [3]
    assert cost[0] == pytest.approx(0.5 + math.hypot(5, 0.5) / 14.0)
    # Weighting the radial term heavily makes the nearer region win.
    idx, _ = associate_rays(o, d, cents, 1.0, 14.0, w_perp=1.0, w_r=10.0)
    assert idx.tolist() == [4]
    # Only incompatible regions: no assignment.
    idx, cost = associate_rays(o, d, cents[:3], 1.0, 14.0)
    assert idx.tolist() == [-1] and np.isinf(cost[0])
    # Limits are inclusive: exactly tau_perp away still associates.
    idx, _ = associate_rays(o, d, np.array([[4.0, 1.0, 0.0]]), 1.0, 14.0)
    assert idx.tolist() == [0]
    # Perpendicular, not in front (d . v = 0): rejected.
    idx, _ = associate_rays(o, d, np.array([[0.0, 0.5, 0.0]]), 1.0, 14.0)
    assert idx.tolist() == [-1]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_association_matches_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    origin = rng.normal(size=3)
    dirs = _unit(rng.normal(size=(300, 3)))
    cents = origin + rng.uniform(-16, 16, size=(40, 3))
    for wp, wr in [(1.0, 1.0), (1.0, 0.0), (0.3, 2.0)]:
        idx, cost = associate_rays(origin, dirs, cents, 1.0, 14.0, wp, wr)
        ref_idx, ref_cost = _brute_associate(origin, dirs, cents, 1.0, 14.0, wp, wr)
        assert (idx >= 0).sum() > 5
        np.testing.assert_array_equal(idx, ref_idx)
        np.testing.assert_allclose(cost, ref_cost)


# ----------------------------------------------------------------------------- mask


def test_erosion_matches_scipy_and_removes_edge_pixels() -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.5, 3.0, size=(60, 80)).astype(np.float32)
    depth[5:40, 10:70] = np.inf
    depth[0:20, 0:30] = 3.5  # >= r_max counts as out of range
    depth[25, 40] = np.nan  # invalid: not out of range, erodes like in-range
    depth[50:60, 60:80] = 7.0  # touches the border
    for r in (0, 1, 3, 4):
        mask, n = out_of_range_mask(depth, 3.5, r)
        oor = depth >= 3.5
        assert n == int(oor.sum())
        ref = oor if r == 0 else ndimage.binary_erosion(oor, np.ones((2 * r + 1,) * 2, bool), border_value=1)
        np.testing.assert_array_equal(mask, ref)
    mask, _ = out_of_range_mask(depth, 3.5, 3)
    assert not mask[25, 40] and not mask[22, 40] and not mask[25, 43]
    assert mask[25, 44] and mask[21, 40]
    assert mask[59, 79]  # image border does not erode


# ----------------------------------------------------------------------------- bins


def test_ray_lands_in_expected_bin() -> None:
    intr = CameraIntrinsics(41, 31, 20.0, 20.0, 20.0, 15.0)
    depth = np.full((31, 41), 1.0, np.float32)
    depth[12:19, 17:24] = np.inf  # 7x7 block: only the centre pixel survives erosion 3
    e = np.zeros(4, np.float32)
    e[2] = 1.0
    fm = FeatureMap(np.broadcast_to(e, (3, 3, 4)).copy(), 31, 41)
    for yaw, (direction, expected_bin) in {
        -math.pi / 2: ((1.0, 0.0, 0.0), 6 * 6 + 3),  # theta = pi, phi = 90 deg
        0.0: ((0.0, 0.0, -1.0), 3 * 6 + 3),  # theta = pi / 2
        math.pi / 2: ((-1.0, 0.0, 0.0), 0 * 6 + 3),  # theta = 0
    }.items():
        pose = camera_pose([0.0, 0.0, 0.0], yaw, 1.0)
        srf = SemanticRayFrontiers(RayFrontierConfig(), rng=0)
        cen = pose[:3, 3] + 5.0 * np.asarray(direction)
        st = srf.accumulate(_obs(depth, pose, intr), fm, np.array([7]), cen[None])
        assert st.n_eroded == 1 and st.n_assigned == 1
        bins, means, w = srf.bin_means(7)
        assert bins.tolist() == [expected_bin] and w.tolist() == [1.0]
        np.testing.assert_allclose(means[0], e)
        sc = srf.scores(e)
        assert sc.best_bin[0] == expected_bin and sc.score[0] == pytest.approx(1.0)
        np.testing.assert_allclose(sc.direction[0], direction, atol=1e-12)
    # Direct checks of the shared binning on known directions (elevation bins).
    dirs = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], _unit(np.array([1.0, 1.0, 0.0]))])
    assert direction_bins(dirs, 30.0).tolist() == [6 * 6 + 0, 6 * 6 + 5, 6 * 6 + 3, 6 * 6 + 1]


# ----------------------------------------------------------------------------- accumulation


def _random_scene(rng: np.random.Generator, dim: int, n_regions: int = 12):
    intr = CameraIntrinsics.from_hfov(64, 48, 90.0)
    fm_list, obs_list = [], []
    for _ in range(6):
        depth = rng.uniform(0.5, 3.0, size=(48, 64)).astype(np.float32)
        r0, c0 = rng.integers(0, 20), rng.integers(0, 30)
        depth[r0 : r0 + 25, c0 : c0 + 30] = np.inf
        depth[rng.integers(0, 48), rng.integers(0, 64)] = np.nan
        pose = camera_pose(rng.uniform(-1, 1, 3) * [1, 0, 1], rng.uniform(-math.pi, math.pi), 1.25)
        obs_list.append(_obs(depth, pose, intr))
        f = _unit(rng.normal(size=(6, 8, dim))).astype(np.float32)
        fm_list.append(FeatureMap(f, 48, 64))
    n = n_regions
    cents = np.c_[rng.uniform(-6, 6, n), rng.uniform(0.3, 1.5, n), rng.uniform(-6, 6, n)]
    ids = rng.permutation(100)[:n_regions]
    return obs_list, fm_list, ids, cents


@pytest.mark.parametrize("weighting", ["uniform", "cost"])
def test_running_average_equals_direct_weighted_mean(weighting: str) -> None:
    rng = np.random.default_rng(11)
    dim = 16
    obs_list, fm_list, ids, cents = _random_scene(rng, dim)
    cfg = RayFrontierConfig(max_rays=60, ray_weight=weighting, tau_perp=1.5)  # type: ignore[arg-type]
    srf = SemanticRayFrontiers(cfg, rng=5)
    sampler = SemanticRayFrontiers(cfg, rng=5)  # same stream: reproduces the sampled pixels
    ref: dict[tuple[int, int], list] = {}
    n_assigned = n_ref = 0
    for obs, fm in zip(obs_list, fm_list, strict=True):
        u, v, _, _ = sampler.sample_rays(obs)
        st = srf.accumulate(obs, fm, ids, cents)
        n_assigned += st.n_assigned
        origin = obs.pose[:3, 3]
        for uu, vv in zip(u, v, strict=True):  # per-ray reference loop
            d = world_directions(np.array([float(uu)]), np.array([float(vv)]), obs.intrinsics, obs.pose)
            m, cost = _brute_associate(origin, d, cents, cfg.tau_perp, cfg.tau_r)
            if m[0] < 0:
                continue
            n_ref += 1
            w = 1.0 if weighting == "uniform" else max(1.0 - cost[0] / 2.0, cfg.min_ray_weight)
            b = int(direction_bins(d, 30.0)[0])
            f = fm.features[(vv * 6) // 48, (uu * 8) // 64].astype(np.float64)
            acc = ref.setdefault((int(ids[m[0]]), b), [np.zeros(dim), 0.0, np.zeros(3)])
            acc[0] += w * f
            acc[1] += w
            acc[2] += w * d[0]
    assert n_assigned == n_ref
    assert len(ref) >= 3
    for rid in ids:
        bins, means, wts = srf.bin_means(int(rid))
        ref_bins = sorted(b for (r, b) in ref if r == rid)
        assert bins.tolist() == ref_bins
        for b, mu, w in zip(bins, means, wts, strict=True):
            s, wr, _ = ref[(int(rid), int(b))]
            assert w == pytest.approx(wr)
            np.testing.assert_allclose(mu, s / wr, rtol=1e-5, atol=1e-6)
        assert srf.has_evidence(int(rid)) == bool(ref_bins)
    # Scores: max over bins of the normalised mean . t, and the best bin's mean direction.
    t = _unit(rng.normal(size=dim))
    sc = srf.scores(t)
    for i, rid in enumerate(ids):
        cand = {b: float(_unit(s) @ t) for (r, b), (s, _, _) in ref.items() if r == rid}
        if not cand:
            assert not sc.has_evidence[i] and np.isnan(sc.score[i]) and sc.best_bin[i] == -1
            continue
        b_best = max(cand, key=lambda b: cand[b])
        assert sc.has_evidence[i] and sc.best_bin[i] == b_best
        assert sc.score[i] == pytest.approx(cand[b_best], abs=1e-6)
        np.testing.assert_allclose(sc.direction[i], _unit(ref[(int(rid), b_best)][2]), atol=1e-6)
    ranked = sc.ranked()
    assert np.all(np.diff([sc.as_dict()[int(r)][0] for r in ranked]) <= 0)
    # Several query forms and canonical phrases: best form minus best canonical, per bin.
    forms, canon = _unit(rng.normal(size=(3, dim))), _unit(rng.normal(size=(2, dim)))
    sc = srf.scores(forms, canon)
    for i, rid in enumerate(ids):
        cand = {
            b: float((forms @ _unit(s)).max() - (canon @ _unit(s)).max())
            for (r, b), (s, _, _) in ref.items()
            if r == rid
        }
        if cand:
            b_best = max(cand, key=lambda b: cand[b])
            assert sc.best_bin[i] == b_best and sc.score[i] == pytest.approx(cand[b_best], abs=1e-6)


def test_ray_budget_and_determinism() -> None:
    rng = np.random.default_rng(2)
    obs_list, fm_list, ids, cents = _random_scene(rng, 8)
    runs = []
    for _ in range(2):
        srf = SemanticRayFrontiers(RayFrontierConfig(max_rays=50), rng=123)
        stats = [srf.accumulate(o, f, ids, cents) for o, f in zip(obs_list, fm_list, strict=True)]
        assert all(s.n_sampled == min(50, s.n_eroded) for s in stats)
        runs.append(srf.scores(np.ones(8)).score)
    np.testing.assert_array_equal(runs[0], runs[1])


# ----------------------------------------------------------------------------- sync


def test_sync_keeps_survivors_drops_vanished_and_folds_merges() -> None:
    rng = np.random.default_rng(7)
    dim = 8
    obs_list, fm_list, ids, cents = _random_scene(rng, dim, n_regions=10)
    cfg = RayFrontierConfig(max_rays=200, tau_perp=2.0)
    srf = SemanticRayFrontiers(cfg, rng=1)
    for o, f in zip(obs_list, fm_list, strict=True):
        srf.accumulate(o, f, ids, cents)
    with_ev = [int(i) for i in ids if srf.has_evidence(int(i))]
    assert len(with_ev) >= 4
    before = {i: srf.bin_means(i) for i in with_ev}
    keep, gone, merged_src, merged_dst = with_ev[0], with_ev[1], with_ev[2], with_ev[3]
    new_ids = np.array([keep, merged_dst, 1000])
    new_cents = np.array([cents[list(ids).index(keep)], cents[list(ids).index(merged_dst)], [0.0, 0.5, 0.0]])
    srf.sync(new_ids, new_cents, merged_into={merged_src: merged_dst, gone: 999})
    # Survivor: unchanged.
    b0, m0, w0 = before[keep]
    b1, m1, w1 = srf.bin_means(keep)
    np.testing.assert_array_equal(b0, b1)
    np.testing.assert_allclose(m0, m1)
    np.testing.assert_allclose(w0, w1)
    # Vanished: dropped (its merge target 999 is not a current region).
    assert not srf.has_evidence(gone) and srf.bin_means(gone)[0].size == 0
    assert not srf.has_evidence(merged_src)
    assert not srf.has_evidence(1000)
    # Merged: bin-wise weighted combination of both memories.
    exp: dict[int, tuple[np.ndarray, float]] = {}
    for rid in (merged_src, merged_dst):
        for b, mu, w in zip(*before[rid], strict=True):
            s, ww = exp.get(int(b), (np.zeros(dim), 0.0))
            exp[int(b)] = (s + mu * w, ww + w)
    b2, m2, w2 = srf.bin_means(merged_dst)
    assert b2.tolist() == sorted(exp)
    for b, mu, w in zip(b2, m2, w2, strict=True):
        s, ww = exp[int(b)]
        assert w == pytest.approx(ww)
        np.testing.assert_allclose(mu, s / ww, atol=1e-9)
    sc = srf.scores(np.ones(dim))
    assert sc.ids.tolist() == new_ids.tolist()
    assert sc.has_evidence.tolist() == [True, True, False]
    # Further accumulation after sync still works (slots / rows reused, compaction).
    for _ in range(3):
        srf.sync(np.array([keep]), new_cents[:1])
        srf.accumulate(obs_list[0], fm_list[0], np.array([keep]), new_cents[:1])
    assert srf.region_ids.tolist() == [keep]


def test_compaction_preserves_memory() -> None:
    rng = np.random.default_rng(9)
    dim = 4
    intr = CameraIntrinsics.from_hfov(64, 48, 90.0)
    depth = np.full((48, 64), np.inf, np.float32)
    srf = SemanticRayFrontiers(RayFrontierConfig(max_rays=400, erosion_px=0, tau_perp=3.0), rng=0)
    fm = FeatureMap(_unit(rng.normal(size=(6, 8, dim))).astype(np.float32), 48, 64)
    pose = camera_pose([0.0, 0.0, 0.0], 0.0, 1.0)
    # Many regions all around, then keep only one: forces compaction of dead rows.
    ang = np.linspace(-math.pi, math.pi, 60, endpoint=False)
    cents = np.c_[3 * np.sin(ang), np.full(60, 1.0), -3 * np.cos(ang)]
    ids = np.arange(60)
    for yaw in np.linspace(-math.pi, math.pi, 12, endpoint=False):
        pose = camera_pose([0.0, 0.0, 0.0], yaw, 1.0)
        srf.accumulate(_obs(depth, pose, intr), fm, ids, cents)
    survivor = next(int(i) for i in ids if srf.has_evidence(int(i)))
    before = srf.bin_means(survivor)
    rows_before = srf.n_rows
    srf.sync(np.array([survivor]), cents[survivor][None])
    assert srf.n_rows < rows_before
    after = srf.bin_means(survivor)
    np.testing.assert_array_equal(before[0], after[0])
    np.testing.assert_allclose(before[1], after[1])


def test_empty_inputs() -> None:
    srf = SemanticRayFrontiers()
    intr = CameraIntrinsics.from_hfov(32, 24, 90.0)
    pose = camera_pose([0.0, 0.0, 0.0], 0.0, 1.0)
    fm = FeatureMap(np.ones((2, 2, 3), np.float32) / math.sqrt(3), 24, 32)
    st = srf.accumulate(_obs(np.full((24, 32), 1.0), pose, intr), fm, np.zeros(0, np.int64), np.zeros((0, 3)))
    assert st.n_sampled == 0 and st.n_assigned == 0
    sc = srf.scores(np.ones(3))
    assert sc.ids.size == 0
    oor = _obs(np.full((24, 32), np.inf), pose, intr)
    st = srf.accumulate(oor, fm, np.array([1]), np.array([[0, 1, -5.0]]))
    assert st.n_assigned > 0
    assert srf.has_evidence(1)
    with pytest.raises(ValueError):
        srf.scores(np.ones(4))
    srf.reset()
    assert not srf.has_evidence(1)


def test_two_vanished_regions_fold_into_a_new_id() -> None:
    rng = np.random.default_rng(21)
    dim = 6
    obs_list, fm_list, ids, cents = _random_scene(rng, dim, n_regions=10)
    srf = SemanticRayFrontiers(RayFrontierConfig(max_rays=200, tau_perp=2.0), rng=4)
    for o, f in zip(obs_list, fm_list, strict=True):
        srf.accumulate(o, f, ids, cents)
    a, b = [int(i) for i in ids if srf.has_evidence(int(i))][:2]
    exp: dict[int, tuple[np.ndarray, float]] = {}
    for rid in (a, b):
        for bb, mu, w in zip(*srf.bin_means(rid), strict=True):
            s, ww = exp.get(int(bb), (np.zeros(dim), 0.0))
            exp[int(bb)] = (s + mu * w, ww + w)
    srf.sync(np.array([5000]), np.zeros((1, 3)), merged_into={a: 5000, b: 5000})
    bins, means, wts = srf.bin_means(5000)
    assert bins.tolist() == sorted(exp)
    for bb, mu, w in zip(bins, means, wts, strict=True):
        s, ww = exp[int(bb)]
        assert w == pytest.approx(ww)
        np.testing.assert_allclose(mu, s / ww, atol=1e-9)
    assert not srf.has_evidence(a) and not srf.has_evidence(b)


# ----------------------------------------------------------------------------- max pooling


def _reference_ray_scores(srf_cfg, obs_list, fm_list, ids, cents, forms, canon, seed):
    """Per-ray reference of ``max`` pooling: {(region id, bin): best ray relevancy} (``ray``:
    minus the ray's best canonical similarity; ``query``: per form, minus that form's)."""
    sampler = SemanticRayFrontiers(srf_cfg, rng=seed)
    ref: dict[tuple[int, int], float] = {}
    for obs, fm in zip(obs_list, fm_list, strict=True):
        u, v, _, _ = sampler.sample_rays(obs)
        for uu, vv in zip(u, v, strict=True):
            d = world_directions(np.array([float(uu)]), np.array([float(vv)]), obs.intrinsics, obs.pose)
            m, _ = _brute_associate(obs.pose[:3, 3], d, cents, srf_cfg.tau_perp, srf_cfg.tau_r)
            if m[0] < 0:
                continue
            f = fm.features[(vv * 6) // 48, (uu * 8) // 64].astype(np.float64)
            if canon is None:
                s = float((forms @ f).max())
            elif srf_cfg.relevancy == "query":
                s = max(float(q @ f - (canon @ q).max()) for q in forms)
            else:
                s = float((forms @ f).max() - (canon @ f).max())
            key = (int(ids[m[0]]), int(direction_bins(d, 30.0)[0]))
            ref[key] = max(ref.get(key, -math.inf), s)
    return ref


@pytest.mark.parametrize(("with_canonical", "relevancy"), [(False, "ray"), (True, "ray"), (True, "query")])
def test_max_pooling_equals_best_ray_reference(with_canonical: bool, relevancy: str) -> None:
    rng = np.random.default_rng(21)
    dim = 16
    obs_list, fm_list, ids, cents = _random_scene(rng, dim)
    forms = _unit(rng.normal(size=(2, dim)))
    canon = _unit(rng.normal(size=(3, dim))) if with_canonical else None
    cfg = RayFrontierConfig(max_rays=60, tau_perp=1.5, pooling="max", relevancy=relevancy)  # type: ignore[arg-type]
    srf = SemanticRayFrontiers(cfg, rng=5)
    srf.set_query(forms, canon)
    for obs, fm in zip(obs_list, fm_list, strict=True):
        srf.accumulate(obs, fm, ids, cents)
    ref = _reference_ray_scores(cfg, obs_list, fm_list, ids, cents, forms, canon, seed=5)
    assert len(ref) >= 3
    sc = srf.scores(forms, canon)
    for i, rid in enumerate(ids):
        cand = {b: s for (r, b), s in ref.items() if r == rid}
        if not cand:
            assert not sc.has_evidence[i]
            continue
        top = max(cand.values())
        assert sc.score[i] == pytest.approx(top, abs=1e-5)
        # Rays of one feature cell can fall into two bins with the same score: any of those.
        assert cand[int(sc.best_bin[i])] == pytest.approx(top, abs=1e-5)
    # The evidence gate keeps exactly the regions whose best ray beats min_score.
    gate = float(np.median(list(ref.values())))
    gated = SemanticRayFrontiers(dataclasses.replace(cfg, min_score=gate), rng=5)
    gated.set_query(forms, canon)
    for obs, fm in zip(obs_list, fm_list, strict=True):
        gated.accumulate(obs, fm, ids, cents)
    sg = gated.scores(forms, canon)
    for i, rid in enumerate(ids):
        best = max((s for (r, _), s in ref.items() if r == rid), default=-math.inf)
        assert bool(sg.has_evidence[i]) == (best > gate)


def test_one_glimpse_survives_max_pooling_but_not_the_mean() -> None:
    """A region whose bin holds 2 target rays among 60 wall rays: the mean scores like a wall, the
    best ray like the target; with canonical "wall" and min_score 0 only max pooling has evidence."""
    intr = CameraIntrinsics.from_hfov(64, 48, 60.0)
    pose = camera_pose(np.zeros(3), 0.0, 1.25)
    depth = np.full((48, 64), np.inf, dtype=np.float32)
    dim = 8
    target, wall = np.eye(dim)[0], _unit(np.eye(dim)[1] + 0.3 * np.eye(dim)[0])
    feats = np.tile(wall.astype(np.float32), (6, 8, 1))
    feats[3, 4] = target  # one feature cell of 8 x 8 px: the far target
    fm = FeatureMap(feats, 48, 64)
    obs = _obs(depth, pose, intr)
    forward = world_directions(np.array([31.5]), np.array([23.5]), intr, pose)[0]
    cents = (pose[:3, 3] + 4.0 * forward)[None, :]
    results = {}
    for pooling in ("mean", "max"):
        cfg = RayFrontierConfig(max_rays=10_000, erosion_px=0, tau_perp=50.0, pooling=pooling, min_score=0.0)
        srf = SemanticRayFrontiers(cfg, rng=0)
        srf.set_query(target, wall[None, :])
        srf.accumulate(obs, fm, np.array([7]), cents)
        results[pooling] = srf.scores(target, wall[None, :])
    assert not results["mean"].has_evidence[0]
    assert results["max"].has_evidence[0]
    assert results["max"].score[0] == pytest.approx(1.0 - float(wall @ target), abs=1e-6)


def test_max_pooling_needs_its_query_and_folds_keep_the_best() -> None:
    rng = np.random.default_rng(3)
    dim = 8
    obs_list, fm_list, ids, cents = _random_scene(rng, dim, n_regions=6)
    q = _unit(rng.normal(size=dim))
    srf = SemanticRayFrontiers(RayFrontierConfig(max_rays=200, tau_perp=2.0, pooling="max"), rng=1)
    with pytest.raises(RuntimeError, match="set_query"):
        srf.accumulate(obs_list[0], fm_list[0], ids, cents)
    srf.set_query(q)
    for o, f in zip(obs_list, fm_list, strict=True):
        srf.accumulate(o, f, ids, cents)
    with pytest.raises(ValueError, match="set_query"):
        srf.scores(_unit(rng.normal(size=dim)))
    sc = srf.scores(q)
    have = [int(i) for i, e in zip(sc.ids, sc.has_evidence, strict=True) if e]
    assert len(have) >= 2
    a, b = have[0], have[1]
    best = {int(i): float(s) for i, s in zip(sc.ids, sc.score, strict=True)}
    keep = [int(i) for i in ids if int(i) != a]
    srf.sync(np.array(keep), cents[[list(ids).index(i) for i in keep]], merged_into={a: b})
    assert srf.scores(q).as_dict()[b][0] == pytest.approx(max(best[a], best[b]))
    # A new query forgets the ray scores: no bin beats -inf until rays arrive again.
    srf.set_query(-q)
    assert not np.any(np.isfinite(srf.scores(-q).score[srf.scores(-q).has_evidence]))


@pytest.mark.parametrize("handover", [False, True])
def test_handover_moves_a_vanished_bin_to_the_region_farther_along_its_rays(handover: bool) -> None:
    """Rays straight ahead fill region 1 (4 m ahead). Region 1 vanishes without a merge; the new
    regions are 2 (7 m ahead: farther along the rays), 3 (2 m ahead: behind region 1, cheaper)
    and 4 (off to the side). With handover the bin goes to region 2 with its memory intact."""
    intr = CameraIntrinsics.from_hfov(64, 48, 20.0)
    pose = camera_pose(np.zeros(3), 0.0, 1.25)
    depth = np.full((48, 64), np.inf, dtype=np.float32)
    dim = 8
    fm = FeatureMap(np.tile(np.eye(dim, dtype=np.float32)[0], (6, 8, 1)), 48, 64)
    obs = _obs(depth, pose, intr)
    o = pose[:3, 3]
    fwd = world_directions(np.array([31.5]), np.array([23.5]), intr, pose)[0]
    side = np.cross(fwd, [0.0, 1.0, 0.0])
    srf = SemanticRayFrontiers(RayFrontierConfig(max_rays=500, erosion_px=0, handover=handover), rng=0)
    srf.accumulate(obs, fm, np.array([1]), (o + 4.0 * fwd)[None, :])
    bins, means, wts = srf.bin_means(1)
    assert bins.size >= 1
    new_ids = np.array([2, 3, 4])
    new_cents = np.stack([o + 7.0 * fwd, o + 2.0 * fwd, o + 4.0 * fwd + 3.0 * side])
    srf.sync(new_ids, new_cents)
    assert not srf.has_evidence(1)
    assert not srf.has_evidence(3) and not srf.has_evidence(4)
    if not handover:
        assert not srf.has_evidence(2)
        return
    b2, m2, w2 = srf.bin_means(2)
    assert b2.tolist() == bins.tolist()
    np.testing.assert_allclose(m2, means)
    np.testing.assert_allclose(w2, wts)
    assert srf.scores(np.eye(dim)[0]).as_dict()[2][0] == pytest.approx(1.0)


# ----------------------------------------------------------------------------- room-type channel

ROOMS = ("Bathroom", "Bedroom", "Kitchen")


def _with_rooms(rng: np.random.Generator, fm: FeatureMap) -> FeatureMap:
    rooms = rng.integers(-1, len(ROOMS), size=fm.features.shape[:2]).astype(np.int16)
    return FeatureMap(fm.features, fm.image_height, fm.image_width, room_ids=rooms, room_types=ROOMS)


@pytest.mark.parametrize("weighting", ["uniform", "cost"])
def test_room_weights_equal_the_per_ray_sums_and_survive_folds(weighting: str) -> None:
    rng = np.random.default_rng(21)
    obs_list, fm_list, ids, cents = _random_scene(rng, 8)
    fm_list = [_with_rooms(rng, fm) for fm in fm_list]
    cfg = RayFrontierConfig(max_rays=80, ray_weight=weighting, tau_perp=1.5)  # type: ignore[arg-type]
    srf = SemanticRayFrontiers(cfg, rng=3)
    sampler = SemanticRayFrontiers(cfg, rng=3)
    assert srf.region_room_weights().shape == (0, 0)
    ref = {int(i): np.zeros(len(ROOMS)) for i in ids}
    for obs, fm in zip(obs_list, fm_list, strict=True):
        u, v, _, _ = sampler.sample_rays(obs)
        srf.accumulate(obs, fm, ids, cents)
        for uu, vv in zip(u, v, strict=True):  # per-ray reference
            d = world_directions(np.array([float(uu)]), np.array([float(vv)]), obs.intrinsics, obs.pose)
            m, cost = _brute_associate(obs.pose[:3, 3], d, cents, cfg.tau_perp, cfg.tau_r)
            room = int(fm.room_ids[(vv * 6) // 48, (uu * 8) // 64])  # type: ignore[index]
            if m[0] < 0 or room < 0:
                continue
            w = 1.0 if weighting == "uniform" else max(1.0 - cost[0] / 2.0, cfg.min_ray_weight)
            ref[int(ids[m[0]])][room] += w
    assert srf.room_types == ROOMS
    got = srf.region_room_weights()
    np.testing.assert_allclose(got, np.stack([ref[int(i)] for i in ids]), rtol=1e-12)
    assert np.count_nonzero(got.sum(axis=1)) >= 3
    # A merge adds the vanished region's counts into the survivor's; a dropped region's are gone.
    have = [int(i) for i, row in zip(ids, got, strict=True) if row.sum() > 0]
    src, dst = have[0], have[1]
    keep_ids = np.array([i for i in ids if int(i) != src])
    keep_cents = np.stack([c for i, c in zip(ids, cents, strict=True) if int(i) != src])
    srf.sync(keep_ids, keep_cents, merged_into={src: dst})
    after = dict(zip(keep_ids.tolist(), srf.region_room_weights(), strict=True))
    np.testing.assert_allclose(after[dst], ref[dst] + ref[src], rtol=1e-12)
    # A feature map with other room types is refused rather than mixed in.
    other = FeatureMap(
        fm_list[0].features,
        48,
        64,
        room_ids=fm_list[0].room_ids,
        room_types=("Kitchen", "Bathroom", "Bedroom"),
    )
    with pytest.raises(ValueError, match="room types changed"):
        srf.accumulate(obs_list[0], other, keep_ids, keep_cents)


def test_feature_map_room_channel_shape_is_checked() -> None:
    f = np.ones((6, 8, 4), dtype=np.float32) / 2.0
    with pytest.raises(ValueError, match="room_ids must be"):
        FeatureMap(f, 48, 64, room_ids=np.zeros((8, 6), dtype=np.int16), room_types=ROOMS)
    with pytest.raises(ValueError, match="no room-type channel"):
        FeatureMap(f, 48, 64).rooms_at_pixels(np.array([0]), np.array([0]))
