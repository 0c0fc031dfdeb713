"""r2f: Repurposing Ray Frontiers for LLM-free open-vocabulary object navigation.

The Python API (:mod:`r2f.api`, names loaded on first use so that ``import r2f`` stays light)::

    import r2f

    cfg = r2f.configure("ours", policy="r2f", max_steps=300)   # the resolved configuration tree
    runner = r2f.make_runner(cfg)                               # simulator + agent
    for episode in r2f.load_episodes("episodes.json.gz"):
        record = r2f.run_episode(runner, episode)               # success, spl, steps, ...
    summary = r2f.evaluate(r2f.configure(episodes="episodes.json.gz", limit=10), "out/eval")
    results = r2f.read_results("out/eval")                      # summary, records, config

See ``README.md`` for the command line, which is a thin layer over the same calls.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

__all__ = ["Results", "configure", "evaluate", "load_episodes", "make_runner", "read_results", "run_episode"]

if TYPE_CHECKING:
    from r2f.api import Results, configure, evaluate, load_episodes, make_runner, read_results, run_episode


def __getattr__(name: str) -> Any:
    if name in __all__:
        from r2f import api

        return getattr(api, name)
    raise AttributeError(f"module 'r2f' has no attribute {name!r}")
