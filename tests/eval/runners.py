"""Picklable fake episode runners for the runner tests (importable by spawned workers)."""

from __future__ import annotations

import os
from typing import Any

from r2f.types import Episode


def fake_record(episode: Episode) -> dict[str, Any]:
    """Deterministic record: even ids succeed with SPL 0.5; steps 10 + id; 0.01 s per step."""
    i = int(episode.episode_id)
    steps = 10 + i
    return {
        "success": i % 2 == 0,
        "spl": 0.5 if i % 2 == 0 else 0.0,
        "steps": steps,
        "episode_s": 0.01 * steps,
        "distance_to_goal": float(i),
        "pid": os.getpid(),
    }


class FakeRunner:
    """Records :func:`fake_record`; raises ``ValueError("boom")`` on ``fail_ids``;
    raises ``KeyboardInterrupt`` (simulated kill) once ``interrupt_after`` episodes ran;
    kills its process on ``die_ids``."""

    def __init__(
        self,
        fail_ids: tuple[str, ...] = (),
        interrupt_after: int | None = None,
        die_ids: tuple[str, ...] = (),
    ) -> None:
        self.fail_ids = fail_ids
        self.interrupt_after = interrupt_after
        self.die_ids = die_ids
        self.calls: list[str] = []

    def __call__(self, episode: Episode) -> dict[str, Any]:
        if self.interrupt_after is not None and len(self.calls) >= self.interrupt_after:
            raise KeyboardInterrupt
        self.calls.append(episode.episode_id)
        if episode.episode_id in self.die_ids:
            os._exit(3)
        if episode.episode_id in self.fail_ids:
            raise ValueError("boom")
        return fake_record(episode)


BUILT: list[int] = []


def build_fake_runner() -> FakeRunner:
    """Factory for :class:`r2f.eval.runner.PerProcess`: records each build in ``BUILT``."""
    BUILT.append(os.getpid())
    return FakeRunner()


def dying_factory() -> FakeRunner:
    """A factory whose worker process dies while building the runner."""
    os._exit(4)
