"""Settings of the frontier-navigation state machine shared by R2F and the baselines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from r2f.checks import Checked, ranged
from r2f.world.frontier_validity import FrontierValidityConfig
from r2f.world.room_prior import RoomPriorConfig
from r2f.world.target import TargetConfig


@dataclass
class FinalLegConfig(Checked):
    """The last leg before STOP: walk to where the object's centre is within reach
    (:mod:`r2f.policy.final_leg`).

    Success counts from the object's centre (ObjectNav: within 1.5 m), and the detector's target
    points cover only what the camera saw of a long object: the near 60% of a bed's top at a
    grazing angle, one end of a sofa. The approach then ends at the reachable point nearest the
    visible part, 1.5-1.8 m from the true centre (the commonest failure at beds and sofas). Two
    rules (``rule``): ``grown-centre`` grows the target blob with the own
    map's occupied voxels joined to it, at the stop decision only
    (:meth:`r2f.world.target.TargetEstimate.footprint_centre`), and walks to the reachable point
    nearest that centre; ``worst-case`` (the ``ours`` preset) takes the depth not seen from the
    category's footprint statistics and walks to where the centre is nearest whatever that depth.
    """

    enabled: bool = False
    """Take the last leg when it helps (see the class docstring and ``rule``). Off here; on in the
    ``ours`` preset with ``rule`` ``worst-case`` and ``distance`` 1.4, which fixed too-far stops
    for a small SPL cost (legs beside objects already within reach); ``grown-centre`` joined
    neighbouring furniture and lost SPL (benchmarks/RESULTS.md). R2F-VLN takes it only with
    ``VLNConfig.final_leg``."""
    rule: Literal["grown-centre", "worst-case"] = "grown-centre"
    """Where the leg ends. ``grown-centre``: the reachable point nearest the own map's grown centre of the
    object (``behind_only``), when the agent stands farther than ``distance`` from it.
    ``worst-case``: how deep the object runs behind its visible face is unknown, so its centre lies
    somewhere between the visible centre and the centre of a deep object of its category
    (:meth:`r2f.world.target.TargetEstimate.deep_centre`); the leg ends at the reachable point whose
    larger distance to those two is least (beside a bed's long side rather than off its foot, where
    a long bed's centre is out of reach), when the agent's own larger distance exceeds ``distance``
    while it stands within ``distance`` of the visible centre (the leg hedges the depth not seen; a
    stop farther from what was seen is the approach's own). Points tried: projections onto the floor
    of ``stand_points_per_ring`` points on rings round the middle of the two centres, every
    ``ring_step`` out to ``accept_distance``."""
    stand_points_per_ring: int = ranged(16, ge=1, le=1000)
    """``worst-case``: points tried per ring (evenly spaced angles)."""
    ring_step: float = ranged(0.3, gt=0.0, le=10.0)
    """``worst-case``: spacing (m) of the rings of points tried."""
    behind_only: bool = True
    """Grow the object only behind what the camera saw
    (:meth:`r2f.world.target.TargetEstimate.hidden_footprint_centre`). False: every occupied
    cell joined to the blob (:meth:`~r2f.world.target.TargetEstimate.footprint_centre`), which
    joined neighbouring furniture (see ``enabled``)."""
    distance: float = ranged(1.0, ge=0.0, le=100.0)
    """No last leg when the agent already stands within this planar distance (m) of the grown
    centre (``grown-centre``: 0.5 m inside the 1.5 m success radius, for the estimate's own
    error), or of both the visible and the deep centre (``worst-case``; the ``ours`` preset: 1.4,
    just inside ``PolicyConfig.accept_distance``: with 1.0 the leg fired in 18 tuning episodes,
    16 of them already successes, and lost 2, SR +0.0, SPL -0.8 [-1.8, +0.1]; 1.5 fixed one stop
    fewer)."""
    min_gain: float = ranged(0.3, ge=0.0, le=100.0)
    """The leg's end must lie at least this much (m) nearer the grown centre than the agent."""
    max_path: float = ranged(4.0, ge=0.0, le=1000.0)
    """The leg's planned path may be at most this long (m): walking round a bed or sofa to its
    side, not a trip to furniture the growth joined by mistake."""
    extra_steps: int = ranged(12, ge=0, le=10**6)
    """Steps allowed beyond the leg's length in forward steps (turns) before STOP anyway."""


@dataclass
class PolicyConfig(Checked):
    """State-machine thresholds. Defaults follow the paper; see ``authors_policy_config``."""

    initial_spin: bool = True
    """Turn a full circle at the start of an episode to seed the map and the ray frontiers
    (turns add no path length, so SPL is unaffected)."""
    evidence_margin: float | None = ranged(None, ge=0.0, le=2.0)
    """R2F: when set, a region has semantic evidence only if its score exceeds the median score
    of the current regions by this much (encoder similarity units); None is the paper's rule
    (any region with rays has evidence). Measured on the 13 ProcTHOR episodes where R2F and
    nearest-frontier differ most: 0.05 with the label encoder lowered SPL, so it is off."""
    goal_snap_max: float = ranged(2.0, ge=0.0, le=100.0)
    """A region whose centroid lies farther than this (m) from its projection onto the
    navigable surface is skipped (authors' code: 2 m)."""
    min_goal_distance: float = ranged(0.5, ge=0.0, le=100.0)
    """Regions whose projected goal is closer than this (m) to the agent are skipped: the
    agent is already there, the region just has not been invalidated yet."""
    max_steps_per_goal: int = ranged(80, ge=1, le=10**6)
    """Give up on a frontier goal (and invalidate it) after this many steps (authors' code: 80)."""
    replan_every: int = ranged(10, ge=1, le=10**6)
    """Replan the path to the current goal every this many steps (the map changes)."""
    max_stalls_per_goal: int = ranged(2, ge=1, le=10**6)
    """Invalidate a goal after this many stalls on the way to it (authors' code: 2)."""
    revisit_radius: float = ranged(0.75, ge=0.0, le=100.0)
    """A region whose navigable projection lies within this distance (m) of a goal already
    reached is skipped: standing there again shows the same view. A frontier seen through a
    window or over furniture regrows after invalidation (new voxels, new centroid) and would
    otherwise pull the agent back to the same spot again and again. 0 disables; the relaxed
    last-resort selection ignores it."""
    avoid_stalled_goals: bool = False
    """Remember the target of every exploration goal given up for stalls
    (``max_stalls_per_goal``), and skip later regions whose navigable projection lies within
    ``revisit_radius`` of one, as for goals already reached. The frontier regrows after
    invalidation, so without this the agent walks back to the spot it could not pass. The
    relaxed last-resort selection ignores it. Off here; on in the ``ours`` preset
    (benchmarks/RESULTS.md)."""
    look_at_preferred_bin: bool = True
    """On arrival at a semantic goal, turn toward the direction of its best bin."""
    stop_distance: float = ranged(0.5, ge=0.0, le=100.0)
    """STOP once the agent is within this planar distance (m) of the detected target point (a
    point on the object's visible surface, so the object's centre lies beyond it; usually the
    path ends first, see ``accept_distance``). 0.25 (the controller's goal radius) moved as many
    stops out of the success disc as into it (benchmarks/RESULTS.md, "Tried and not adopted")."""
    accept_distance: float = ranged(1.5, ge=0.0, le=100.0)
    """When the approach path ends (at the reachable point closest to the target) farther than
    ``stop_distance`` from a measured target point, STOP anyway within this distance (wall-mounted
    or furniture-surrounded targets cannot be reached closer); farther, reject it and explore."""
    precise_goal_radius: float | None = ranged(None, ge=0.0, le=100.0)
    """Arrival radius (m) on the margin-free last bit of an approach (the path to the reachable
    point nearest the target, planned once the margin-keeping path has ended); None: the
    controller's ``goal_radius`` (0.25 m), so the agent may STOP up to that far short of the
    point nearest the object. 0: walk on while a forward step still gets nearer the path's end,
    as close as the body and the action space allow; it fixed one too-far stop and cost every
    approach a little SPL, so None stays (benchmarks/RESULTS.md, "Tried and not adopted")."""
    frontier_validity: FrontierValidityConfig = field(default_factory=FrontierValidityConfig)
    """Which frontier regions are goals: no mapped obstacle between a region and its floor
    projection (:mod:`r2f.world.frontier_validity`)."""
    approach_hidden_centre: bool = False
    """Approach the estimated centre of a large object's hidden footprint
    (:class:`r2f.world.target.TargetConfig`) instead of the middle of its visible face, when the
    detour to it is short (:class:`r2f.policy.approach.Approach`). Off here (the paper stops at
    the visible face); on in the ``ours`` preset together with ``target.category_footprint_prior``
    and ``hidden_centre_min_shift``; with the square prior alone it moved as many stops out of the
    success disc as into it (benchmarks/RESULTS.md)."""
    hidden_centre_min_shift: float = ranged(0.25, ge=0.0, le=100.0)
    """With ``approach_hidden_centre``, the hidden centre is approached only when it lies at least
    this far (m) from the visible centre (the controller's goal radius: a smaller shift changes no
    stop, but approaching a cached centre changes the views and can re-anchor the target on a
    neighbouring instance); otherwise the approach follows the visible centre as it is refined
    (a chair, a plant)."""
    target: TargetConfig = field(default_factory=TargetConfig)
    """How the approach target is estimated from the detector's target points."""
    room_prior: RoomPriorConfig = field(default_factory=RoomPriorConfig)
    """R2F: the room-prior tier between semantic evidence and the nearest frontier
    (:mod:`r2f.world.room_prior`)."""
    final_leg: FinalLegConfig = field(default_factory=FinalLegConfig)
    """The last leg before STOP, toward the object's centre in the own map."""
    max_approach_steps: int = ranged(60, ge=1, le=10**6)
    """Give up an approach (reject the candidate, resume exploring) after this many steps
    (counted from the first depth measurement of the target with
    ``approach_cap_from_measurement``); at a measured target within ``accept_distance`` the
    approach STOPs instead, as on a stall beside it."""
    approach_cap_counts_progress: bool = True
    """Steps that shortened the planned path to the target do not count against
    ``max_approach_steps``: the cap counts the approach's steps less the forward steps' worth
    of path gained between the first plan (of the leg) and the latest replan, so it bounds the
    steps wasted (turns, stalls, detours), not the walk (a target seen 3 m away through a
    doorway can be 12 m away by path). False is the original cap (benchmarks/RESULTS.md)."""
    approach_cap_from_measurement: bool = True
    """Count ``max_approach_steps`` from the step at which depth first measured the target, not
    from the detection. A target detected beyond the depth range is followed along its ray
    first, and from a glimpse through a doorway that leg alone can take most of the cap. Each
    leg keeps the cap: the leg beyond range ends at the first measurement (or rejects an
    estimate reached without the target showing up in depth), so an approach takes at most
    twice ``max_approach_steps``. False is the original cap."""
    rejected_radius: float = ranged(1.0, ge=0.0, le=100.0)
    """A detection within this distance (m) of a rejected candidate does not retrigger."""
    bump_motion: float = ranged(0.01, ge=0.0, le=10.0)
    """A MOVE_FORWARD that moved the agent less than this (m) counts as a bump; the next forward
    move is replaced by one turn toward the path."""
    bump_sweep: bool = False
    """While following a path, a spot where a forward step bumped is left by the free heading
    nearest the path (:class:`r2f.planning.controller.BlockedHeadings`): forward at it, or turns
    toward it, headings that bumped there skipped. False: the bump rule alone (one turn toward
    the path before pushing again), which in a gap between two discrete headings turns back and
    forth until the stall recovery. Off here; on in the ``ours`` preset (benchmarks/RESULTS.md)."""
    no_goal_turns: int = ranged(24, ge=0, le=10**6)
    """With no frontier left, look around for this many turns before terminating with STOP."""
    max_floor_frontier_points: int = ranged(400, ge=1, le=10**7)
    """The 2D-frontier fallback considers at most this many frontier cells (evenly subsampled)."""
    min_floor_frontier_distance: float = ranged(1.5, ge=0.0, le=100.0)
    """2D frontier cells closer than this (m) are ignored by the fallback: the floor right around
    the agent is below the camera's field of view and stays unknown."""
    max_planning_candidates: int = ranged(8, ge=1, le=10**4)
    """At most this many candidate goals are tried (projection + planning) per selection."""
    distance_weight: float = ranged(0.0, ge=0.0, le=1e6)
    """R2F: a region's utility is ``S_m - distance_weight * path_length`` (similarity units per
    metre); 0 is the paper's pure score ranking (ties to the nearer region). Measured with the
    label encoder on 60 ProcTHOR episodes (benchmarks/RESULTS.md): 0.02 gave SPL 0.532 against
    0.528, within noise, so the paper's rule stays the default."""

    def check(self) -> None:
        if self.accept_distance < self.stop_distance:
            raise ValueError(
                f"PolicyConfig.accept_distance ({self.accept_distance}) must be >= stop_distance "
                f"({self.stop_distance}): a path end nearer than stop_distance is already a STOP"
            )


def authors_policy_config() -> PolicyConfig:
    """The released R2F code's policy constants (MIT; linked from the paper's project page)."""
    return PolicyConfig(initial_spin=False, max_steps_per_goal=80, max_stalls_per_goal=2)
