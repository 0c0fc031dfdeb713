"""Oracle frontier choice: how much any frontier-scoring rule could gain over nearest-frontier.

The ``oracle-frontier`` policy shares everything with nearest-frontier (perception, detector,
approach and stop, recovery, frontier validity) except goal selection: it takes the frontier
candidate with the least *path length to the frontier + true geodesic distance from the frontier
to the nearest success point* (the simulator's ground truth: the goals' 1.5 m discs on the
navigable floor). R2F's semantic tiers, the room prior and the value map are all ways of guessing
that second term; with it known, the greedy choice is a practical ceiling for them (not a proof
of one: a non-greedy rule could do better, and the shared approach and stop are unchanged).
A diagnostic only: the policy reads ground truth and is never registered in the package.

Run: ``python -m benchmarks.oracle_frontier --episodes FILE.json.gz --out DIR [--workers 2]
[--set KEY=VALUE ...] [--limit N]``, then ``r2f compare NEAREST_FRONTIER_DIR DIR``. The output
folder is an ordinary ``r2f eval`` folder (episodes.jsonl, summary.json, config.yaml).
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from r2f.config import ExperimentConfig, experiment_config, save_config
from r2f.eval.episodes import load_episodes
from r2f.eval.metrics import success_points
from r2f.eval.runner import PerProcess, run_evaluation
from r2f.experiment import EpisodeRunner, EpisodeRunnerFactory
from r2f.language.query import TargetQuery
from r2f.policy.goals import GoalStrategy, nearest_goal
from r2f.policy.registry import POLICIES, PolicyParts, PolicySpec, register
from r2f.policy.state_machine import FrontierNavigationPolicy
from r2f.policy.types import Candidate, ExplorationGoal
from r2f.sim.navigation import NavGrid
from r2f.types import Episode, Observation
from r2f.world import WorldModel

log = logging.getLogger(__name__)

POLICY_NAME = "oracle-frontier"

GroundTruth = Callable[[], tuple[NavGrid, NDArray[np.float64]]]
"""Called at the episode's first goal choice: the scene's navigable grid and the episode's
success points (M, 3)."""


class OracleGoal(GoalStrategy):
    """The candidate of least path length + true distance onward to the goal (ground truth)."""

    def __init__(self) -> None:
        self.ground_truth: GroundTruth | None = None
        """Set by :class:`OracleEpisodeRunner` before each episode."""
        self._onward: tuple[NavGrid, NDArray[np.float64]] | None = None

    def reset(self, query: TargetQuery | None) -> None:
        self._onward = None

    def _onward_field(self) -> tuple[NavGrid, NDArray[np.float64]]:
        """The grid and (nz, nx) grid distance from every cell to the nearest success point."""
        if self._onward is None:
            if self.ground_truth is None:
                raise RuntimeError(
                    "oracle-frontier needs its ground truth; run it through OracleEpisodeRunner"
                )
            nav, points = self.ground_truth()
            self._onward = (nav, nav.grid_distance_field_to(points))
        return self._onward

    def choose(
        self, obs: Observation, world: WorldModel, candidates: list[Candidate]
    ) -> ExplorationGoal | None:
        if not candidates:
            return None
        nav, field = self._onward_field()
        onward = nav.grid_values_at(field, np.stack([c.target for c in candidates]))
        if not np.isfinite(onward).any():
            return nearest_goal(candidates, reason="oracle-nearest")
        cost = np.array([c.path_length for c in candidates]) + onward
        k = int(np.argmin(cost))  # first minimum: ties go to the nearer candidate
        c = candidates[k]
        return ExplorationGoal(c.target, c.region_id, c.centroid, score=-float(cost[k]), reason="oracle")


def _build(parts: PolicyParts) -> FrontierNavigationPolicy:
    return FrontierNavigationPolicy(
        parts.planner, OracleGoal(), parts.state_machine, parts.controller, name=POLICY_NAME
    )


if POLICY_NAME not in POLICIES:  # imported again in every spawn worker
    register(PolicySpec(POLICY_NAME, _build, summary="diagnostic: frontier nearest the goal (ground truth)"))


@dataclass
class OracleEpisodeRunner:
    """``Episode -> record``: hands the policy the episode's ground truth, then runs it."""

    runner: EpisodeRunner

    def __call__(self, episode: Episode) -> dict[str, Any]:
        sim, metrics = self.runner.sim, self.runner.metrics
        centres = np.stack([np.asarray(g.position, dtype=np.float64) for g in episode.goals])

        def truth() -> tuple[NavGrid, NDArray[np.float64]]:
            nav = sim.navgrid  # the episode's scene is loaded by now
            return nav, success_points(nav, centres, metrics.success_radius, metrics.success_point_spacing)

        goals = self.runner.agent.policy.goals
        assert isinstance(goals, OracleGoal)
        goals.ground_truth = truth
        return self.runner(episode)


@dataclass
class OracleRunnerFactory:
    """Picklable: builds the per-process runner in each worker."""

    config: ExperimentConfig

    def __call__(self) -> OracleEpisodeRunner:
        return OracleEpisodeRunner(EpisodeRunnerFactory(self.config)())


def _positive(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def run(args: argparse.Namespace) -> None:
    """Evaluate the oracle on ``args.episodes`` into ``args.out`` (see the module docstring)."""
    cfg = experiment_config(
        None, None, args.set, episodes=args.episodes, policy=POLICY_NAME,
        max_steps=args.max_steps, planning=args.planning,
    )  # fmt: skip
    episodes = load_episodes(args.episodes)
    if any(e.instruction_text for e in episodes):
        raise ValueError(f"{args.episodes}: oracle-frontier is for ObjectNav episodes, not VLN")
    episodes = episodes[: args.limit] if args.limit else episodes
    EpisodeRunnerFactory(cfg).check()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    save_config(cfg, out / "config.yaml")
    run_evaluation(
        episodes,
        PerProcess(OracleRunnerFactory(cfg)),
        out,
        workers=args.workers,
        policy=POLICY_NAME,
        encoder=cfg.agent.encoder.name,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--workers", type=_positive, default=1)
    ap.add_argument("--limit", type=_positive, default=None)
    ap.add_argument("--max-steps", type=_positive, default=None, help="run.max_steps (default 500)")
    ap.add_argument("--planning", default=None, help="agent.planning (default grid)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="config override")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    try:
        run(args)
    except (ValueError, OSError) as e:  # bad episodes file, override, output folder: one line
        print(f"error: {e}", file=sys.stderr)
        raise SystemExit(2) from None


if __name__ == "__main__":
    main()
