"""Old against new code of the hot paths in one process: same inputs, same results, time ratio.

The old code is read from a checkout of an older commit (``--old-tree``, e.g. made with
``git worktree add --detach OLD 5973450``) and loaded under private module names next to
this tree's; each round alternates which side runs first, so both see the same machine load.

* ``mapping``: :meth:`OccupancyMap.integrate` on the mapping benchmark's frames
  (:func:`benchmarks.mapping.render_stream`), frame by frame; asserts identical maps (values,
  block slot order, change stamps, update counts, block table) after every round. ``--parallel``: this
  tree's threaded kernel (``OccupancyConfig.parallel``) as "new" against this tree's serial
  one as "old" (CPU times then count the calling thread only).
* ``label``: :meth:`LabelEncoder.encode_semantic` on the semantic frames of the demo episode
  (the frames ``r2f bench step`` sees); asserts identical features. Warm: every id already
  resolved; ``cold``: each round starts like an episode, with no id resolved.
* ``raster``: :meth:`Rasterizer.render` on that episode's camera poses; asserts identical rgb,
  depth and semantics. ``--raster-house REF`` (repeatable, e.g. ``houses.jsonl.gz#17``) adds
  the same on a ProcTHOR house: 60 level camera poses at random navigable points (seed 0).

Run: ``python -m benchmarks.side_by_side --old-tree DIR [--what mapping,label,raster]
[--rounds N] [--json]``. Times are per call: median wall ms and mean thread-CPU ms.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import logging
import os
import sys
import time
import types
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)


def _load_old(old_tree: Path, rel: str, name: str, replace: dict[str, str] | None = None) -> types.ModuleType:
    """Module ``name`` from ``old_tree / rel`` (its source with ``replace`` applied)."""
    path = old_tree / rel
    if not path.is_file():
        raise SystemExit(f"--old-tree: {path} does not exist")
    # The old kernels compile afresh: numba's on-disk cache would file them in the old tree's
    # __pycache__ under this private module name, and a later normal run of that tree would
    # then fail to import them (ModuleNotFoundError: _old_r2f_...).
    src = path.read_text().replace("cache=True", "cache=False")
    for a, b in (replace or {}).items():
        if a not in src:
            raise SystemExit(f"--old-tree: {rel} has no line {a!r} to redirect")
        src = src.replace(a, b)
    spec = importlib.util.spec_from_loader(name, loader=None)
    assert spec is not None
    mod = importlib.util.module_from_spec(spec)
    mod.__file__ = str(path)
    sys.modules[name] = mod
    exec(compile(src, str(path), "exec"), mod.__dict__)  # our own older source
    return mod


def _alternate(rounds: int, calls: Mapping[str, Callable[..., Any]], n: int) -> dict[str, dict[str, float]]:
    """Run ``calls[side](i)`` for i in range(n), sides alternating first; per-call timings."""
    wall: dict[str, list[float]] = {k: [] for k in calls}
    cpu: dict[str, list[float]] = {k: [] for k in calls}
    names = list(calls)
    for r in range(rounds):
        order = names if r % 2 == 0 else names[::-1]
        for i in range(n):
            for side in order:
                c0, t0 = time.thread_time(), time.perf_counter()
                calls[side](i)
                wall[side].append(time.perf_counter() - t0)
                cpu[side].append(time.thread_time() - c0)
    return {
        k: {
            "median_wall_ms": round(1e3 * float(np.median(wall[k])), 3),
            "mean_cpu_ms": round(1e3 * float(np.mean(cpu[k])), 3),
        }
        for k in calls
    }


def _ratio(res: dict[str, dict[str, float]]) -> dict[str, float]:
    return {
        "wall_ratio_old_new": round(
            res["old"]["median_wall_ms"] / max(res["new"]["median_wall_ms"], 1e-9), 2
        ),
        "cpu_ratio_old_new": round(res["old"]["mean_cpu_ms"] / max(res["new"]["mean_cpu_ms"], 1e-9), 2),
    }


def bench_mapping(old_tree: Path, rounds: int, frames: int, parallel: bool = False) -> dict[str, Any]:
    from benchmarks.mapping import render_stream
    from r2f.mapping.config import OccupancyConfig
    from r2f.mapping.occupancy import OccupancyMap

    _load_old(old_tree, "r2f/mapping/_kernels.py", "_old_r2f_mapping_kernels")
    old = _load_old(
        old_tree,
        "r2f/mapping/occupancy.py",
        "_old_r2f_mapping_occupancy",
        {"from r2f.mapping import _kernels as K": "import _old_r2f_mapping_kernels as K"},
    )
    intr, stream, _ = render_stream(frames)
    cfg = OccupancyConfig()
    new_cfg = OccupancyConfig(parallel=parallel)
    # --parallel: this tree's threaded kernel against this tree's serial one.
    old_cls = OccupancyMap if parallel else old.OccupancyMap
    for m in (old_cls(cfg), OccupancyMap(new_cfg)):  # compile / load the numba caches
        m.integrate(stream[0][0], intr, stream[0][1])
    timings: dict[str, dict[str, list[float]]] = {"old": {"w": [], "c": []}, "new": {"w": [], "c": []}}
    for r in range(rounds):
        maps = {"old": old_cls(cfg), "new": OccupancyMap(new_cfg)}
        calls = {k: (lambda i, m=m: m.integrate(stream[i][0], intr, stream[i][1])) for k, m in maps.items()}
        if r % 2:
            calls = dict(reversed(list(calls.items())))
        for k, v in _alternate(1, calls, len(stream)).items():
            timings[k]["w"].append(v["median_wall_ms"])
            timings[k]["c"].append(v["mean_cpu_ms"])
        a, b = maps["old"], maps["new"]
        if not (
            a.update_count == b.update_count
            and np.array_equal(a.block_coords(), b.block_coords())
            and np.array_equal(a.block_log_odds(), b.block_log_odds())
            and np.array_equal(a._stamp[: a.n_blocks], b._stamp[: b.n_blocks])
            and np.array_equal(a._codes[: a.n_blocks], b._codes[: b.n_blocks])
            and np.array_equal(a._cslots[: a.n_blocks], b._cslots[: b.n_blocks])
        ):
            raise SystemExit("mapping: old and new maps differ")
    res = {
        k: {
            "median_wall_ms": round(float(np.median(v["w"])), 3),
            "mean_cpu_ms": round(float(np.mean(v["c"])), 3),
        }
        for k, v in timings.items()
    }
    return {"frames": len(stream), "rounds": rounds, "identical_maps": True, **res, **_ratio(res)}


def _demo_frames() -> tuple[list[Any], list[Any], Any, Any]:
    """Semantic frames and camera poses of the demo episode (what ``r2f bench step`` runs),
    with the label encoder and the rasteriser that produced them."""
    from r2f.demo import run_demo
    from r2f.perception import label as L
    from r2f.sim import rasterizer as R

    sems: list[Any] = []
    poses: list[Any] = []
    objs: dict[str, Any] = {}
    enc0, ren0 = L.LabelEncoder.encode_semantic, R.Rasterizer.render

    def enc(self: Any, semantic: Any) -> Any:
        sems.append(np.array(semantic))
        objs["enc"] = self
        return enc0(self, semantic)

    def ren(self: Any, pose: Any) -> Any:
        poses.append(np.array(pose))
        objs["ren"] = self
        return ren0(self, pose)

    L.LabelEncoder.encode_semantic, R.Rasterizer.render = enc, ren  # type: ignore[method-assign]
    try:
        run_demo(seed=0, out_dir=None, gif=False, progress=False)
    finally:
        L.LabelEncoder.encode_semantic, R.Rasterizer.render = enc0, ren0  # type: ignore[method-assign]
    return sems, poses, objs["enc"], objs["ren"]


def bench_label(old_tree: Path, rounds: int, sems: list[Any], enc: Any) -> dict[str, Any]:
    old = _load_old(old_tree, "r2f/perception/label.py", "_old_r2f_perception_label")
    # The old encoder normalises with the old tree's l2_normalize, not this tree's.
    old.l2_normalize = _load_old(old_tree, "r2f/perception/base.py", "_old_r2f_perception_base").l2_normalize
    encs = {
        "old": old.LabelEncoder(category_of={}, text_model=enc.text_model),
        "new": type(enc)(category_of={}, text_model=enc.text_model),
    }
    for e in encs.values():
        e._lut, e._table = enc._lut.copy(), enc._table.copy()
    for a, b in zip(
        (encs["old"].encode_semantic(s) for s in sems),
        (encs["new"].encode_semantic(s) for s in sems),
        strict=True,
    ):
        if not np.array_equal(a, b):
            raise SystemExit("label: old and new features differ")
    res = _alternate(
        rounds, {k: (lambda i, e=e: e.encode_semantic(sems[i])) for k, e in encs.items()}, len(sems)
    )
    # Cold: each round starts like an episode, no instance id resolved yet (the texts stay
    # embedded), so the frames where new objects come into view resolve their ids.
    cold_encs = {
        "old": old.LabelEncoder(category_of=enc._category_of, text_model=enc.text_model),
        "new": type(enc)(category_of=enc._category_of, text_model=enc.text_model),
    }

    def cold_call(i: int, e: Any) -> Any:
        if i == 0:
            e.reset(category_of=enc._category_of)
        return e.encode_semantic(sems[i])

    for a, b in zip(*([cold_call(i, e) for i in range(len(sems))] for e in cold_encs.values()), strict=True):
        if not np.array_equal(a, b):
            raise SystemExit("label (cold): old and new features differ")
    cold = _alternate(rounds, {k: (lambda i, e=e: cold_call(i, e)) for k, e in cold_encs.items()}, len(sems))
    return {
        "frames": len(sems),
        "rounds": rounds,
        "identical_features": True,
        **res,
        **_ratio(res),
        "cold": {**cold, **_ratio(cold)},
    }


def bench_raster(old_tree: Path, rounds: int, poses: list[Any], ren: Any) -> dict[str, Any]:
    old = _load_old(old_tree, "r2f/sim/rasterizer.py", "_old_r2f_sim_rasterizer")
    args = (
        ren._vertices,
        ren._triangles,
        ren._rgb_table,
        ren._sem_table,
        ren.intrinsics,
        ren._near,
        ren._tol,
        0.0,
        ren._r_max,
    )
    rs = {"old": old.Rasterizer(*args), "new": type(ren)(*args)}
    for r in rs.values():
        r._r_min = ren._r_min
    for p in poses:
        if not all(
            np.array_equal(a, b, equal_nan=True)
            for a, b in zip(rs["old"].render(p), rs["new"].render(p), strict=True)
        ):
            raise SystemExit("raster: old and new frames differ")
    res = _alternate(rounds, {k: (lambda i, r=r: r.render(poses[i])) for k, r in rs.items()}, len(poses))
    return {"poses": len(poses), "rounds": rounds, "identical_frames": True, **res, **_ratio(res)}


def _house_raster(ref: str, n_poses: int = 60) -> tuple[list[Any], Any]:
    """Camera poses at random navigable points of ProcTHOR house ``ref`` and its rasteriser."""
    import math

    from r2f.geometry import camera_pose
    from r2f.scene.procthor import load_scene
    from r2f.sim.config import SimConfig
    from r2f.sim.navigation import NavGrid
    from r2f.sim.renderer import Renderer

    cfg = SimConfig.preset("paper")
    try:
        scene = load_scene(ref, config=cfg.scene)
    except (ValueError, OSError) as e:
        raise SystemExit(f"--raster-house {ref}: {e}") from None
    grid = NavGrid(scene, cfg.nav)
    cells = np.argwhere(grid.components == grid.largest_component)
    rng = np.random.default_rng(0)
    points = grid.cell_to_world(cells[rng.choice(len(cells), n_poses)])
    h = cfg.embodiment.camera_height
    poses = [camera_pose(p, rng.uniform(-math.pi, math.pi), h) for p in points]
    return poses, Renderer(scene, cfg.render)._rasterizer


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--old-tree", type=Path, required=True, help="checkout of the older commit")
    ap.add_argument("--what", default="mapping,label,raster")
    ap.add_argument("--rounds", type=int, default=4)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--parallel", action="store_true", help="new side: OccupancyConfig(parallel=True)")
    ap.add_argument("--raster-house", action="append", default=[], help="also raster a ProcTHOR house ref")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, stream=sys.stderr)
    what = [w for w in a.what.split(",") if w]
    bad = set(what) - {"mapping", "label", "raster"}
    if bad or a.rounds < 1:
        raise SystemExit(f"--what takes mapping,label,raster (got {sorted(bad)}); --rounds >= 1")
    # The houses first: a bad reference fails before the minutes of the benchmarks.
    houses = {ref: _house_raster(ref) for ref in a.raster_house} if "raster" in what else {}
    out: dict[str, Any] = {"load_start": os.getloadavg()[0]}
    if "mapping" in what:
        out["mapping"] = bench_mapping(a.old_tree, a.rounds, a.frames, a.parallel)
    if "label" in what or "raster" in what:
        sems, poses, enc, ren = _demo_frames()
        if "label" in what:
            out["label"] = bench_label(a.old_tree, a.rounds, sems, enc)
        if "raster" in what:
            out["raster"] = bench_raster(a.old_tree, a.rounds, poses, ren)
            for ref, (house_poses, house_ren) in houses.items():
                out[f"raster {ref}"] = bench_raster(a.old_tree, a.rounds, house_poses, house_ren)
    out["load_end"] = os.getloadavg()[0]
    if a.json:
        sys.stdout.write(json.dumps(out) + "\n")
    else:
        sys.stdout.write("".join(f"{k}: {v}\n" for k, v in out.items()))


if __name__ == "__main__":
    main()
