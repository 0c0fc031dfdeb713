"""Planner benchmark: GridPlanner timings on synthetic house-like grids.

Each grid is a walled house of 5 m rooms joined by 1 m doors, with random
furniture blocks and its last 20 % (along X) unknown, at 0.1 m cells. Timed
(median of ``--repeats`` calls, after one warm-up that compiles the numba
kernels): ``update`` (inflation + cost grid), ``plan`` to the far corner
(through unknown), across the known part, a short hop, and to a goal inside a
wall (snapping), ``distances_from`` (full Dijkstra flood) and ``path_lengths``
to 50 goals.

Run: ``python -m benchmarks.planning [--sizes 100 200 400] [--cpu-time] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.planning.grid_planner import CellClass, GridPlanner

log = logging.getLogger(__name__)


def house_grid(n: int, seed: int = 0) -> NDArray[np.uint8]:
    """(n, n) codes: outer walls, 5 m rooms with 1 m doors, furniture, unknown tail."""
    g = np.full((n, n), CellClass.FREE, np.uint8)
    g[0, :] = g[-1, :] = g[:, 0] = g[:, -1] = CellClass.OBSTACLE
    for k in range(50, n - 1, 50):
        g[k, :] = CellClass.OBSTACLE
        g[:, k] = CellClass.OBSTACLE
        for d in range(25, n, 50):
            g[k, d - 5 : d + 5] = CellClass.FREE
            g[d - 5 : d + 5, k] = CellClass.FREE
    rng = np.random.default_rng(seed)
    for _ in range(n * n // 1000):
        i, j = rng.integers(5, n - 10, 2)
        g[i : i + 6, j : j + 4] = CellClass.OBSTACLE
    g[:, int(0.8 * n) :] = CellClass.UNKNOWN
    return g


def _median_ms(f: Callable[[], object], repeats: int) -> float:
    """Median milliseconds per call: wall clock, or this thread's CPU time with
    ``--cpu-time`` (robust on a shared, loaded machine)."""
    clock = time.thread_time if _CPU_TIME else time.perf_counter
    ts = []
    for _ in range(repeats):
        t0 = clock()
        f()
        ts.append(clock() - t0)
    return float(np.median(ts) * 1e3)


_CPU_TIME = False


def run(sizes: list[int], repeats: int = 30) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    res = 0.1
    for n in sizes:
        g = house_grid(n)
        p = GridPlanner()
        p.update(g, (0.0, 0.0), res)
        side = n * res
        start = np.array([1.0, 1.0])
        snapped = p.nearest_traversable(start, radius=1.0)
        if snapped is not None:
            start = snapped
        far = np.array([side - 1.0, side - 1.0])
        across = np.array([0.75 * side, 1.0])
        near = start + 0.5
        wall = np.array([5.0, 2.0])  # on the first interior wall
        goals = np.random.default_rng(1).uniform(0.5, side - 0.5, (50, 2))
        p.plan(start, far)  # warm-up / compile
        row: dict[str, Any] = {
            "grid": f"{n}x{n}",
            "cells": n * n,
            "update_ms": _median_ms(partial(p.update, g, (0.0, 0.0), res), repeats),
            "plan_far_ms": _median_ms(partial(p.plan, start, far), repeats),
            "plan_across_ms": _median_ms(partial(p.plan, start, across), repeats),
            "plan_near_ms": _median_ms(partial(p.plan, start, near), repeats),
            "plan_snap_ms": _median_ms(partial(p.plan, start, wall), repeats),
            "distances_from_ms": _median_ms(partial(p.distances_from, start), repeats),
            "path_lengths_50_ms": _median_ms(partial(p.path_lengths, start, goals), repeats),
        }
        wp = p.plan(start, far)
        row["far_waypoints"] = 0 if wp is None else len(wp)
        out.append(row)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--cpu-time", action="store_true", help="time with thread CPU time, not wall clock")
    args = ap.parse_args(argv)
    global _CPU_TIME
    _CPU_TIME = args.cpu_time
    rows = run(args.sizes, args.repeats)
    if args.json:
        json.dump(rows, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    keys = [k for k in rows[0] if k != "grid"]
    sys.stdout.write("grid      " + " ".join(f"{k:>18}" for k in keys) + "\n")
    for r in rows:
        vals = " ".join(f"{r[k]:>18.2f}" if isinstance(r[k], float) else f"{r[k]:>18}" for k in keys)
        sys.stdout.write(f"{r['grid']:<10}{vals}\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
