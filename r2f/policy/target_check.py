"""The seam between the state machine and a check of candidates before STOP (R2F-VLN's landmarks).

:class:`TargetCheck` is what ObjectNav policies use: a detection starts the approach, and the
approach's end is the STOP. R2F-VLN's :class:`r2f.policy.landmark_check.LandmarkCheck` decides
instead which instance to approach, verifies landmarks before stopping, and may send the agent
on. The state machine calls these hooks at fixed points and never the other way round; a check
acts on the machine only through its public operations (``begin_approach``,
``reject_candidate``, ``select_goal``, ``approach_step``, ``stop``).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from r2f.language.query import TargetQuery
from r2f.types import Action, Observation
from r2f.world import WorldModel
from r2f.world.detector import Detection

if TYPE_CHECKING:
    from r2f.policy.state_machine import FrontierNavigationPolicy


class TargetCheck:
    """No check: approach every detection and STOP where the approach ends."""

    machine: FrontierNavigationPolicy

    def bind(self, machine: FrontierNavigationPolicy) -> None:
        """Called once by the machine the check serves."""
        self.machine = machine

    def reset(self, query: TargetQuery | None) -> None:
        """A new episode searches for ``query`` (called after the machine's own reset)."""

    def before_step(self, obs: Observation, world: WorldModel) -> None:
        """At the start of every step, before the machine reads the detection."""

    def on_detection(
        self, obs: Observation, world: WorldModel, point: NDArray[np.float64], measured: bool
    ) -> None:
        """The detector fired at ``point`` (3,) away from any rejected candidate; ``measured``:
        from depth, else a beyond-range estimate."""
        self.machine.begin_approach(point, measured)

    def accepts_refinement(self, det: Detection) -> bool:
        """Whether this frame's detection may refine the approach target."""
        return True

    def on_reject(self, point: NDArray[np.float64]) -> NDArray[np.float64]:
        """The candidate at ``point`` (3,) is given up; the point to remember as rejected."""
        return point

    def during_approach(self, world: WorldModel) -> None:
        """Before each approach step."""

    def final_leg_allowed(self) -> bool:
        """Whether the approach under way ends at the target object (the last leg may follow)."""
        return True

    def at_target(self, obs: Observation, world: WorldModel, reason: str) -> Action:
        """The approach ended at the target for ``reason``: the next action (here STOP)."""
        return self.machine.stop(reason)

    def verify(self, obs: Observation, world: WorldModel) -> Action:
        """One step of the ``VERIFY`` mode (never entered without a check)."""
        raise NotImplementedError(f"{self.machine.name} has no verification stage")

    def when_exploration_ends(self, obs: Observation, world: WorldModel) -> Action | None:
        """No frontier is left and the machine would STOP: another action instead, or None."""
        return None
