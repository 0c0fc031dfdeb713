"""Navigation benchmark: success rate, SPL and time per episode of several policies on the same episodes.

Each policy runs through :func:`r2f.eval.runner.run_evaluation` (resumable: an interrupted
run continues where it stopped) into ``OUT/<policy>/``; the last line with ``--json`` is
one JSON object ``{"episodes_file", "max_steps", "policies": {name: summary}}`` plus the
SPL ratio of the first policy over each other one.

Run: ``python -m benchmarks.navigation --episodes FILE.json.gz --out DIR
[--policies r2f nearest-frontier] [--workers 2] [--max-steps 500] [--json]``.
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

from r2f.config import experiment_config
from r2f.eval.episodes import load_episodes
from r2f.eval.runner import PerProcess, run_evaluation
from r2f.experiment import EpisodeRunnerFactory

log = logging.getLogger(__name__)


def run_navigation_benchmark(
    episodes_file: str,
    out_dir: str,
    policies: list[str],
    workers: int = 1,
    max_steps: int | None = None,
    planning: str | None = None,
    encoder: str | None = None,
) -> dict[str, Any]:
    episodes = load_episodes(episodes_file)
    task = "vln" if any(e.instruction_text for e in episodes) else "objectnav"
    summaries: dict[str, Any] = {}
    cfg = experiment_config(episodes=episodes_file)
    for policy in policies:
        cfg = experiment_config(
            episodes=episodes_file, policy=policy, encoder=encoder, planning=planning, max_steps=max_steps
        )
        factory = EpisodeRunnerFactory(cfg)
        factory.check()
        summaries[policy] = run_evaluation(
            episodes,
            PerProcess(factory),
            Path(out_dir) / f"{policy}-{cfg.agent.planning}",
            workers=workers,
            task=task,
            policy=policy,
            encoder=cfg.agent.encoder.name,
        )
    result: dict[str, Any] = {
        "episodes_file": episodes_file,
        "max_steps": cfg.run.max_steps,
        "planning": cfg.agent.planning,
        "policies": summaries,
    }
    first = policies[0]
    for other in policies[1:]:
        base = summaries[other]["spl"]
        result[f"spl_ratio_{first}_over_{other}"] = summaries[first]["spl"] / base if base else None
    return result


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--policies", nargs="+", default=["r2f", "nearest-frontier"])
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=None, help="run.max_steps (default 500)")
    ap.add_argument("--planning", default=None, help="agent.planning (default grid)")
    ap.add_argument("--encoder", default=None, help="agent.encoder.name (default label)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING)
    result = run_navigation_benchmark(
        args.episodes, args.out, args.policies, args.workers, args.max_steps, args.planning, args.encoder
    )
    for name, s in result["policies"].items():
        print(
            f"{name:>18}: episodes {s['episodes']}  SR {s['success_rate']:.3f}  "
            f"SPL {s['spl']:.3f}  "
            f"steps {s['mean_steps']:.1f}  s/episode {s['mean_episode_s']:.2f}  "
            f"ms/step {s['mean_step_ms']:.1f}"
        )
    if args.json:
        print(json.dumps(result, default=str))


if __name__ == "__main__":
    main()
