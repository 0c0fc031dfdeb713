"""Mapping benchmark: r2f's occupancy map against OctoMap on the same depth stream.

One generated house (:func:`r2f.housegen.house.generate_house`, seed 2, 10 rooms,
about 127 m^2; the area is reported with the figures), a real trajectory
through it (the start, then every room's centre in nearest-first order along the
simulator's shortest paths, 0.25 m steps facing the direction of travel, a
45-degree-step spin in each room), ``frames`` poses picked evenly along it and
rendered once by the built-in simulator (640x480 z-depth, ``inf`` beyond r_max).

Per frame, side by side under the same machine load:

* r2f: :meth:`OccupancyMap.integrate` (default config: projective, 0.1 m, r_max 3.5 m);
* OctoMap (``pyoctomap``): ``OcTree(0.1)``, two ``insertPointCloud`` calls from the
  camera centre: the finite returns with no range limit (each is a hit), and the
  out-of-range (``inf``) pixels as points 2 x r_max along their rays with
  ``max_range = r_max`` (OctoMap then marks them free up to r_max and inserts no
  hit), which is exactly r2f's model. OctoMap's default sensor model (hit 0.7,
  miss 0.4, clamping 0.12 / 0.97) equals r2f's defaults. ``discretize=True``
  (OctoMap's own fast path for dense clouds, one ray per end voxel) is used for
  the timed run unless ``octomap_discretize=False``.

Reported: per-frame times (r2f's frames alternate with OctoMap's, so each starts with the caches
OctoMap left; ``r2f_consecutive_ms_per_frame`` is the same frames into a fresh map one after the
other, the maps asserted identical), speedup, ``agreement`` (fraction of voxels observed
by both maps whose free/occupied class agrees), bytes per observed voxel, and
frontier extraction + region clustering time on the final whole-house map.
Run: ``python -m benchmarks.mapping [--frames N] [--json]`` (or ``r2f bench mapping``).
"""

from __future__ import annotations

import argparse
import itertools
import logging
import math
import sys
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray
from threadpoolctl import ThreadpoolController

from benchmarks.output import write_result
from r2f.mapping.config import MappingConfig
from r2f.mapping.frontiers import FrontierExtractor
from r2f.mapping.occupancy import OccupancyMap, VoxelClass
from r2f.mapping.regions import FrontierRegions
from r2f.types import CameraIntrinsics

log = logging.getLogger(__name__)


def _polygon_area_centroid(poly: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
    x, z = poly[:, 0], poly[:, 1]
    xn, zn = np.roll(x, -1), np.roll(z, -1)
    cross = x * zn - xn * z
    a = cross.sum() / 2.0
    if abs(a) < 1e-9:
        return 0.0, poly.mean(axis=0)
    cx = ((x + xn) * cross).sum() / (6.0 * a)
    cz = ((z + zn) * cross).sum() / (6.0 * a)
    return abs(a), np.array([cx, cz])


def house_trajectory(
    sim: Any, step: float = 0.25, spin_deg: float = 45.0
) -> list[tuple[NDArray[np.float64], float]]:
    """(position, yaw) poses: start, then each room centre nearest-first, spinning in each room."""
    pos = sim.agent_state().position.copy()
    yaw = float(sim.agent_state().yaw)
    targets = []
    for room in sim.scene.rooms:
        _, c = _polygon_area_centroid(np.asarray(room.polygon, dtype=np.float64))
        targets.append(sim.snap_to_navigable(np.array([c[0], sim.navgrid.floor_y, c[1]])))
    poses: list[tuple[NDArray[np.float64], float]] = []

    def spin(p: NDArray[np.float64], y0: float) -> float:
        n = round(360.0 / spin_deg)
        for k in range(n):
            poses.append((p.copy(), y0 + math.radians(spin_deg) * k))
        return y0

    spin(pos, yaw)
    remaining = list(range(len(targets)))
    while remaining:
        dists = [sim.geodesic_distance(pos, targets[i]) for i in remaining]
        k = int(np.argmin(dists))
        if not math.isfinite(dists[k]):
            break
        tgt = targets[remaining.pop(k)]
        path = sim.shortest_path(pos, tgt)
        for a, b in itertools.pairwise(path):
            seg = b - a
            length = float(math.hypot(seg[0], seg[2]))
            if length < 1e-6:
                continue
            yaw = math.atan2(-seg[0], -seg[2])
            for s in np.arange(0.0, length, step):
                poses.append((a + seg * (s / length), yaw))
        pos = tgt.copy()
        spin(pos, yaw)
    return poses


def render_stream(
    frames: int, seed: int = 2, n_rooms: int | None = 10
) -> tuple[CameraIntrinsics, list[tuple[NDArray[np.float32], NDArray[np.float64]]], dict[str, Any]]:
    """Render ``frames`` depth images along a trajectory through generated house ``seed``."""
    from r2f.housegen.house import generate_house
    from r2f.scene.procthor import load_scene
    from r2f.sim.builtin import BuiltinSimulator

    scene = load_scene(generate_house(seed, n_rooms=n_rooms))
    sim = BuiltinSimulator()
    sim.set_scene(scene)
    poses = house_trajectory(sim)
    pick = np.unique(np.linspace(0, len(poses) - 1, frames).round().astype(int))
    stream = []
    t0 = time.perf_counter()
    for i in pick:
        obs = sim.render_at(poses[i][0], poses[i][1])
        stream.append((np.ascontiguousarray(obs.depth, dtype=np.float32), obs.pose.copy()))
    area = float(sum(_polygon_area_centroid(np.asarray(r.polygon, float))[0] for r in scene.rooms))
    info = {
        "house_seed": seed,
        "house_rooms": len(scene.rooms),
        "house_area_m2": round(area, 1),
        "trajectory_poses": len(poses),
        "render_s": round(time.perf_counter() - t0, 1),
        "floor_y": float(sim.navgrid.floor_y),
    }
    return sim.intrinsics, stream, info


def _octomap_insert(
    tree: Any,
    depth: NDArray[np.float32],
    intr: CameraIntrinsics,
    pose: NDArray[np.float64],
    rays: NDArray[np.float64],
    r_max: float,
    discretize: bool,
) -> None:
    finite = np.isfinite(depth) & (depth > 0)
    oor = np.isposinf(depth)
    origin = np.ascontiguousarray(pose[:3, 3], dtype=np.float64)
    rot = pose[:3, :3]
    pts = (rays[finite] * depth[finite][:, None].astype(np.float64)) @ rot.T + origin
    tree.insertPointCloud(np.ascontiguousarray(pts), origin, -1.0, True, discretize)
    d = rays[oor] @ rot.T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    far = origin + d * (2.0 * r_max)
    tree.insertPointCloud(np.ascontiguousarray(far), origin, r_max, False, discretize)


def run_mapping_benchmark(
    frames: int = 120,
    as_json: bool = False,
    seed: int = 2,
    octomap_discretize: bool = True,
    frontier_every: int = 5,
) -> dict[str, Any]:
    """Run the benchmark (see the module docstring); returns the results dict.

    With ``as_json`` the last line written to stdout is one JSON object of the results;
    otherwise a human-readable table is written.
    """
    import pyoctomap

    if frames < 1:
        raise ValueError("frames must be >= 1")
    cfg = MappingConfig()
    oc = cfg.occupancy
    intr, stream, info = render_stream(frames, seed)
    floor_y = info["floor_y"]
    log.info("rendered %d frames in %.1f s", len(stream), info["render_s"])
    from r2f.geometry import pixel_rays_camera

    rays = pixel_rays_camera(intr).astype(np.float64)
    # Warm up (numba compilation / cache load) on a throwaway map.
    warm = OccupancyMap(oc)
    warm.integrate(stream[0][0], intr, stream[0][1])
    FrontierRegions(cfg.region).update(FrontierExtractor(cfg.frontier).update(warm, floor_y))
    omap = OccupancyMap(oc)
    tree = pyoctomap.OcTree(oc.voxel_size)
    fe = FrontierExtractor(cfg.frontier)
    fr = FrontierRegions(cfg.region, voxel_size=oc.voxel_size)
    t_r2f, t_oct, t_front, c_r2f, c_oct = [], [], [], [], []
    # One BLAS thread for the whole loop: OctoMap's point transforms are (N, 3) @ (3, 3)
    # products, and with more threads OpenBLAS's workers keep spinning after each one,
    # through the next r2f frame (measured: r2f CPU time twice its wall time, the spin
    # competing with it for the second core). Neither side uses BLAS threads for work here.
    blas_one = ThreadpoolController().select(user_api="blas").limit(limits=1)
    for k, (depth, pose) in enumerate(stream):
        c0, t0 = time.process_time(), time.perf_counter()
        omap.integrate(depth, intr, pose)
        c1, t1 = time.process_time(), time.perf_counter()
        _octomap_insert(tree, depth, intr, pose, rays, oc.r_max, octomap_discretize)
        c2, t2 = time.process_time(), time.perf_counter()
        t_r2f.append(t1 - t0)
        t_oct.append(t2 - t1)
        c_r2f.append(c1 - c0)
        c_oct.append(c2 - c1)
        if frontier_every and (k + 1) % frontier_every == 0:
            t3 = time.perf_counter()
            fr.update(fe.update(omap, floor_y), agent_position=pose[:3, 3] - np.array([0.0, 1.25, 0.0]))
            t_front.append(time.perf_counter() - t3)
    # The same frames again into a fresh map, one after the other: each r2f frame above starts
    # right after an OctoMap insertion of tens of ms, with cold caches; a robot's loop sits
    # between the two (render/encode between frames). Both figures are reported.
    consecutive_map, t_consecutive = OccupancyMap(oc), []
    for depth, pose in stream:
        t0 = time.perf_counter()
        consecutive_map.integrate(depth, intr, pose)
        t_consecutive.append(time.perf_counter() - t0)
    blas_one.restore_original_limits()
    (idx_a, lo_a), (idx_b, lo_b) = consecutive_map.observed_voxels(), omap.observed_voxels()
    if not (np.array_equal(idx_a, idx_b) and np.array_equal(lo_a, lo_b)):
        raise RuntimeError("the consecutive r2f pass built another map than the interleaved one")
    # Agreement on voxels observed by both maps.
    idx, lo = omap.observed_voxels()
    ours = omap.classify_log_odds(lo)
    centres = np.ascontiguousarray(omap.index_to_world(idx))
    t0 = time.perf_counter()
    theirs = np.asarray(tree.getLabels(centres))
    t_labels = time.perf_counter() - t0
    known = (theirs >= 0) & (ours != VoxelClass.UNKNOWN)
    ours_occ = ours[known] == VoxelClass.OCCUPIED
    theirs_occ = theirs[known] == 1
    agreement = float(np.mean(ours_occ == theirs_occ)) if known.any() else float("nan")
    occ_agree = (
        float(np.sum(ours_occ & theirs_occ) / max(np.sum(ours_occ | theirs_occ), 1)) if known.any() else 0.0
    )
    # Frontiers + regions on the final whole-house map, from scratch.
    ft, rt = [], []
    n_front = n_reg = 0
    for _ in range(7):
        fe_full = FrontierExtractor(cfg.frontier)
        fr_full = FrontierRegions(cfg.region, voxel_size=oc.voxel_size)
        t0 = time.perf_counter()
        pts = fe_full.update(omap, floor_y)
        t1 = time.perf_counter()
        upd = fr_full.update(pts)
        t2 = time.perf_counter()
        ft.append(t1 - t0)
        rt.append(t2 - t1)
        n_front, n_reg = len(pts), len(upd.regions)
    nav = omap.navigability_2d(floor_y)
    observed = omap.observed_voxel_count()
    nbytes = omap.nbytes
    omap.compact()
    r2f_ms = 1e3 * float(np.mean(t_r2f))
    oct_ms = 1e3 * float(np.mean(t_oct))
    res: dict[str, Any] = {
        "frames": len(stream),
        "image": f"{intr.width}x{intr.height}",
        "r2f_ms_per_frame": round(r2f_ms, 3),
        "r2f_ms_per_frame_median": round(1e3 * float(np.median(t_r2f)), 3),
        "r2f_consecutive_ms_per_frame": round(1e3 * float(np.mean(t_consecutive)), 3),
        "r2f_consecutive_ms_per_frame_median": round(1e3 * float(np.median(t_consecutive)), 3),
        "octomap_ms_per_frame": round(oct_ms, 3),
        "octomap_ms_per_frame_median": round(1e3 * float(np.median(t_oct)), 3),
        "r2f_cpu_ms_per_frame": round(1e3 * float(np.mean(c_r2f)), 3),
        "octomap_cpu_ms_per_frame": round(1e3 * float(np.mean(c_oct)), 3),
        "speedup_cpu": round(float(np.sum(c_oct)) / max(float(np.sum(c_r2f)), 1e-9), 2),
        "octomap_discretize": octomap_discretize,
        "blas_threads": 1,
        "speedup": round(oct_ms / r2f_ms, 2),
        "speedup_median": round(float(np.median(t_oct)) / float(np.median(t_r2f)), 2),
        "agreement": round(agreement, 4),
        "occupied_iou": round(occ_agree, 4),
        "voxels_observed_r2f": observed,
        "voxels_observed_both": int(known.sum()),
        "r2f_voxels_known_to_octomap": round(float(known.sum()) / max(observed, 1), 4),
        "r2f_bytes_per_voxel": round(nbytes / max(observed, 1), 2),
        "r2f_bytes_per_voxel_compacted": round(omap.nbytes / max(observed, 1), 2),
        "r2f_nbytes": nbytes,
        "octomap_bytes": int(tree.memoryUsage()),
        "octomap_bytes_per_r2f_voxel": round(int(tree.memoryUsage()) / max(observed, 1), 2),
        "frontier_ms": round(1e3 * float(np.median(ft)) + 1e3 * float(np.median(rt)), 3),
        "frontier_extract_ms": round(1e3 * float(np.median(ft)), 3),
        "region_cluster_ms": round(1e3 * float(np.median(rt)), 3),
        "frontier_voxels": n_front,
        "frontier_regions": n_reg,
        "frontier_incremental_ms_mean": round(1e3 * float(np.mean(t_front)), 3) if t_front else None,
        "nav_free_area_m2": round(float(np.sum(nav.grid == VoxelClass.FREE)) * nav.resolution**2, 1),
        "octomap_label_query_s": round(t_labels, 2),
        **info,
    }
    write_result(res, as_json)
    return res


def compare_methods(frames: int = 40, seed: int = 2, as_json: bool = False) -> dict[str, Any]:
    """Integration variants on one stream against full-resolution 3D-DDA (every pixel's ray).

    For each variant: CPU ms per frame, ``agree`` (class agreement on voxels both
    observe), ``cover`` (share of the reference's observed voxels the variant observes)
    and ``occ_iou`` (IoU of the occupied sets).
    """
    from r2f.mapping.config import OccupancyConfig

    intr, stream, _ = render_stream(frames, seed)
    variants = {
        "projective_hit_stride1": OccupancyConfig(),
        "projective_hit_stride2": OccupancyConfig(hit_stride=2),
        "raycast_stride4": OccupancyConfig(method="raycast", ray_stride=4),
        "raycast_stride2": OccupancyConfig(method="raycast", ray_stride=2),
        "raycast_stride1": OccupancyConfig(method="raycast", ray_stride=1),
    }
    maps: dict[str, OccupancyMap] = {}
    cpu: dict[str, float] = {}
    for name, vc in variants.items():
        OccupancyMap(vc).integrate(stream[0][0], intr, stream[0][1])  # warm up
        m = OccupancyMap(vc)
        t0 = time.process_time()
        for depth, pose in stream:
            m.integrate(depth, intr, pose)
        cpu[name] = 1e3 * (time.process_time() - t0) / len(stream)
        maps[name] = m
    ref = maps["raycast_stride1"]
    idx, lo = ref.observed_voxels()
    rc = ref.classify_log_odds(lo)
    out: dict[str, Any] = {"frames": len(stream), "reference": "raycast_stride1"}
    for name, m in maps.items():
        c = m.classify_index(idx)
        both = c != VoxelClass.UNKNOWN
        occ, occ_ref = c == VoxelClass.OCCUPIED, rc == VoxelClass.OCCUPIED
        out[name] = {
            "cpu_ms_per_frame": round(cpu[name], 3),
            "agree": round(float(np.mean(c[both] == rc[both])), 4),
            "cover": round(float(np.mean(both)), 4),
            "occ_iou": round(float(np.sum(occ & occ_ref) / max(np.sum(occ | occ_ref), 1)), 4),
        }
    write_result(out, as_json, width=24)
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--octomap-full-rays", action="store_true", help="insertPointCloud with discretize=False")
    ap.add_argument("--methods", action="store_true", help="compare integration variants instead")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    if a.methods:
        compare_methods(min(a.frames, 40), a.seed, a.json)
        return
    run_mapping_benchmark(a.frames, a.json, a.seed, octomap_discretize=not a.octomap_full_rays)


if __name__ == "__main__":
    main()
