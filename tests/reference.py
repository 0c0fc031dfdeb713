"""Brute-force references shared by the tests."""

from __future__ import annotations

import heapq
import math

import numpy as np


def brute_dijkstra(cost: np.ndarray, start: tuple[int, int]) -> np.ndarray:
    """Textbook heap Dijkstra on an 8-connected grid of per-cell costs (``inf`` = blocked), in cell units.

    An edge costs its length times the mean cost of its two cells; a diagonal needs both
    side cells passable (no corner cutting). A boolean grid is ``np.where(ok, 1.0, np.inf)``.
    """
    nx, nz = cost.shape
    dist = np.full(cost.shape, np.inf)
    dist[start] = 0.0
    pq = [(0.0, start)]
    while pq:
        d, (i, j) = heapq.heappop(pq)
        if d > dist[i, j]:
            continue
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                if di == 0 and dj == 0:
                    continue
                a, b = i + di, j + dj
                if not (0 <= a < nx and 0 <= b < nz) or not np.isfinite(cost[a, b]):
                    continue
                if di and dj and not (np.isfinite(cost[a, j]) and np.isfinite(cost[i, b])):
                    continue
                nd = d + math.hypot(di, dj) * 0.5 * (cost[i, j] + cost[a, b])
                if nd < dist[a, b] - 1e-12:
                    dist[a, b] = nd
                    heapq.heappush(pq, (nd, (a, b)))
    return dist
