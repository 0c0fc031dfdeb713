"""Settings of the frontier-navigation state machine shared by R2F and the baselines."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from r2f.world.frontier_validity import FrontierValidityConfig
from r2f.world.room_prior import RoomPriorConfig
from r2f.world.target import TargetConfig


@dataclass
class FinalLegConfig:
    """The last leg before STOP: walk to where the object's centre is within reach
    (:mod:`r2f.policy.final_leg`).

    Success counts from the object's centre (ObjectNav: within 1.5 m), and the detector's target
    points cover only what the camera saw of a long object: the near 60% of a bed's top at a
    grazing angle, one end of a sofa. The approach then ends at the reachable point nearest the
    visible part, 1.5-1.8 m from the true centre (untuned split at 016b6c1: 10 of 17 failures,
    all beds and sofas). Two rules (``rule``): ``grown-centre`` grows the target blob with the own
    map's occupied voxels joined to it, at the stop decision only
    (:meth:`r2f.world.target.TargetEstimate.footprint_centre`), and walks to the reachable point
    nearest that centre; ``worst-case`` (the ``ours`` preset) takes the depth not seen from the
    category's footprint statistics and walks to where the centre is nearest whatever that depth.
    """

    enabled: bool = False
    """Take the last leg when it helps (see the class docstring and ``rule``). Off here; on in the ``ours``
    preset with ``rule`` ``worst-case`` and ``distance`` 1.4 (benchmarks/RESULTS.md, session 11):
    against no leg, tuning split SR +0.7 points [+0.0, +1.9] (2 too-far stops fixed, none made), SPL
    -0.2 [-1.0, +0.6]; validation part SR +0.4 [+0.0, +1.1] (1 fixed, none made), SPL -0.1 [-0.7,
    +0.5]; the cost is legs taken beside objects the agent already stood close enough to (8 and 6 of
    267 episodes). R2F-VLN takes it only with ``VLNConfig.final_leg``. ``grown-centre`` (session 7),
    growing every joined cell (``behind_only`` False), whole tuning split: SR -0.7 points [-3.0,
    +1.1], SPL -1.1 [-2.4, +0.0] (3 too-far stops fixed, 4 made): in 22 of 30 legs the visible
    centre was already within 0.3 m of the true one, and the growth joined neighbouring furniture of
    the same height (a coffee table, a nightstand, a sink, a stand under a screen). Growing behind
    the view only: tuning split SR +0.4 [-0.7, +1.5], SPL -0.6 [-1.3, +0.2]; fresh episodes in the
    same houses (``dev_val``, never tuned on): SR +0.0 [-1.1, +1.1], SPL -0.6 [-1.4, +0.1], 1 of 7
    too-far stops fixed: at beds seen by their foot the map holds too little of the far half for the
    growth to reach the centre."""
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
    stand_points_per_ring: int = 16
    """``worst-case``: points tried per ring (evenly spaced angles)."""
    ring_step: float = 0.3
    """``worst-case``: spacing (m) of the rings of points tried."""
    behind_only: bool = True
    """Grow the object only behind what the camera saw
    (:meth:`r2f.world.target.TargetEstimate.hidden_footprint_centre`). False: every occupied
    cell joined to the blob (:meth:`~r2f.world.target.TargetEstimate.footprint_centre`), which
    joined neighbouring furniture (see ``enabled``)."""
    distance: float = 1.0
    """No last leg when the agent already stands within this planar distance (m) of the grown
    centre (``grown-centre``: 0.5 m inside the 1.5 m success radius, for the estimate's own
    error), or of both the visible and the deep centre (``worst-case``; the ``ours`` preset: 1.4,
    just inside ``PolicyConfig.accept_distance``: with 1.0 the leg fired in 18 tuning episodes,
    16 of them already successes, and lost 2, SR +0.0, SPL -0.8 [-1.8, +0.1]; 1.5 fixed one stop
    fewer)."""
    min_gain: float = 0.3
    """The leg's end must lie at least this much (m) nearer the grown centre than the agent."""
    max_path: float = 4.0
    """The leg's planned path may be at most this long (m): walking round a bed or sofa to its
    side, not a trip to furniture the growth joined by mistake."""
    extra_steps: int = 12
    """Steps allowed beyond the leg's length in forward steps (turns) before STOP anyway."""

    def __post_init__(self) -> None:
        for name in ("distance", "min_gain", "max_path"):
            value = getattr(self, name)
            if not value >= 0:
                raise ValueError(f"FinalLegConfig.{name} must be >= 0 m, got {value}")
        if self.extra_steps < 0:
            raise ValueError(f"FinalLegConfig.extra_steps must be >= 0, got {self.extra_steps}")
        if self.rule not in ("grown-centre", "worst-case"):
            raise ValueError(f"FinalLegConfig.rule must be grown-centre or worst-case, got {self.rule!r}")
        if self.stand_points_per_ring < 1:
            n = self.stand_points_per_ring
            raise ValueError(f"FinalLegConfig.stand_points_per_ring must be >= 1, got {n}")
        if not 0.0 < self.ring_step < float("inf"):
            raise ValueError(f"FinalLegConfig.ring_step must be a finite length > 0 m, got {self.ring_step}")


@dataclass
class PolicyConfig:
    """State-machine thresholds. Defaults follow the paper; see ``authors_policy_config``."""

    initial_spin: bool = True
    """Turn a full circle at the start of an episode to seed the map and the ray frontiers
    (turns add no path length, so SPL is unaffected)."""
    evidence_margin: float | None = None
    """R2F: when set, a region has semantic evidence only if its score exceeds the median score
    of the current regions by this much (encoder similarity units); None is the paper's rule
    (any region with rays has evidence). Measured on the 13 ProcTHOR episodes where R2F and
    nearest-frontier differ most: 0.05 with the label encoder lowered SPL, so it is off."""
    goal_snap_max: float = 2.0
    """A region whose centroid lies farther than this (m) from its projection onto the
    navigable surface is skipped (authors' code: 2 m)."""
    min_goal_distance: float = 0.5
    """Regions whose projected goal is closer than this (m) to the agent are skipped: the
    agent is already there, the region just has not been invalidated yet."""
    max_steps_per_goal: int = 80
    """Give up on a frontier goal (and invalidate it) after this many steps (authors' code: 80)."""
    replan_every: int = 10
    """Replan the path to the current goal every this many steps (the map changes)."""
    max_stalls_per_goal: int = 2
    """Invalidate a goal after this many stalls on the way to it (authors' code: 2)."""
    revisit_radius: float = 0.75
    """A region whose navigable projection lies within this distance (m) of a goal already
    reached is skipped: standing there again shows the same view. A frontier seen through a
    window or over furniture regrows after invalidation (new voxels, new centroid) and would
    otherwise pull the agent back to the same spot again and again. 0 disables; the relaxed
    last-resort selection ignores it."""
    avoid_stalled_goals: bool = False
    """Remember the target of every exploration goal given up for stalls
    (``max_stalls_per_goal``), and skip later regions whose navigable projection lies within
    ``revisit_radius`` of one, as for goals already reached. The frontier regrows after
    invalidation, so without this the agent walks back to the same spot it could not pass (a
    planned path its discrete headings cannot follow: dev_tune 104-0 spent 248 of its 500 steps
    wedged there on three more goals at the same frontier). The relaxed last-resort selection
    ignores it. Off here; on in the ``ours`` preset (tuning split: that episode becomes a success,
    no other changes; validation split: no change; benchmarks/RESULTS.md, session 12)."""
    look_at_preferred_bin: bool = True
    """On arrival at a semantic goal, turn toward the direction of its best bin."""
    stop_distance: float = 0.5
    """STOP once the agent is within this planar distance (m) of the detected target point (a
    point on the object's visible surface, so the object's centre lies beyond it; usually the
    path ends first, see ``accept_distance``). 0.25 (the controller's goal radius) together with
    ``approach_hidden_centre`` was measured on the whole tuning split: SR -0.7 points [-3.0, +1.1],
    stops too far 7 -> 9 (benchmarks/RESULTS.md "Geometry of the failures"), so 0.5 stays."""
    accept_distance: float = 1.5
    """When the approach path ends (at the reachable point closest to the target) farther than
    ``stop_distance`` from a measured target point, STOP anyway within this distance (wall-mounted
    or furniture-surrounded targets cannot be reached closer); farther, reject it and explore."""
    precise_goal_radius: float | None = None
    """Arrival radius (m) on the margin-free last bit of an approach (the path to the reachable
    point nearest the target, planned once the margin-keeping path has ended); None: the
    controller's ``goal_radius`` (0.25 m), so the agent may STOP up to that far short of the
    point nearest the object. 0: walk on while a forward step still gets nearer the path's end
    (the controller's overshoot guard), as close as the body and the action space allow. 0 on the
    tuning split (benchmarks/RESULTS.md, session 11): SR +0.4 points [+0.0, +1.1] (1 too-far bed
    stop fixed), SPL -0.6 [-1.0, +0.2] (126 episodes lose a little: every approach walks its last
    0.1-0.25 m); so None stays."""
    frontier_validity: FrontierValidityConfig = field(default_factory=FrontierValidityConfig)
    """Which frontier regions are goals: no mapped obstacle between a region and its floor
    projection (:mod:`r2f.world.frontier_validity`)."""
    approach_hidden_centre: bool = False
    """Approach the estimated centre of a large object's hidden footprint (the square-footprint
    prior, :class:`r2f.world.target.TargetConfig`) instead of the middle of its visible face,
    when the detour to it is short (:class:`r2f.policy.approach.Approach`). Off here (the
    paper stops at the visible face); on in the ``ours`` preset together with
    ``target.category_footprint_prior`` and ``hidden_centre_min_shift``: whole tuning split SR +0.0
    points [-1.5, +1.5] (2 too-far stops fixed, 2 made), validation part SR +1.1 [+0.0, +2.6] (3
    fixed, 0 made), VLN tuning split SR +0.7 [-1.4, +2.8]; SPL -0.2 / +0.1 / +0.0
    (benchmarks/RESULTS.md, session 8). With the square prior alone it fixed face-only bed stops
    but lost as many elsewhere (SR -0.7 points [-3.0, +1.1] on the tuning split; RESULTS "Geometry
    of the failures")."""
    hidden_centre_min_shift: float = 0.25
    """With ``approach_hidden_centre``, the hidden centre is approached only when it lies at least
    this far (m) from the visible centre (the controller's goal radius: a smaller shift changes no
    stop); otherwise the approach follows the visible centre as it is refined (a chair, a plant).
    Measured with the category footprint prior, against the preset without the hidden-centre
    approach: with 0 (always the hidden centre) SR +0.7 / +1.5 / -1.4 points on the tuning split,
    the validation part and the VLN tuning split; with 0.25, +0.0 / +1.1 / +0.7 (0.25 lost two
    beds whose small shift had tipped a knife-edge stop into the disc; 0 lost VLN chairs approached
    at a cached centre 0.01-0.15 m from the visible one, which then took other views, 51-0). 0.25
    is kept: non-negative on all three splits, fewer side effects."""
    target: TargetConfig = field(default_factory=TargetConfig)
    """How the approach target is estimated from the detector's target points."""
    room_prior: RoomPriorConfig = field(default_factory=RoomPriorConfig)
    """R2F: the room-prior tier between semantic evidence and the nearest frontier
    (:mod:`r2f.world.room_prior`)."""
    final_leg: FinalLegConfig = field(default_factory=FinalLegConfig)
    """The last leg before STOP, toward the object's centre in the own map."""
    max_approach_steps: int = 60
    """Give up an approach (reject the candidate, resume exploring) after this many steps
    (counted from the first depth measurement of the target with
    ``approach_cap_from_measurement``); at a measured target within ``accept_distance`` the
    approach STOPs instead, as on a stall beside it."""
    approach_cap_counts_progress: bool = True
    """Steps that shortened the planned path to the target do not count against
    ``max_approach_steps``: the cap counts the approach's steps less the forward steps' worth
    of path gained between the first plan (of the leg) and the latest replan, so it bounds the
    steps wasted (turns, stalls, detours), not the walk. A target seen 2.7 m away through a
    doorway can be 11.7 m away by path (tuning split 118-0: the sofa, 2.7 m of path left, was
    rejected at the cap; 110-1 likewise), and 60 steps do not cover such a walk. On with
    ``approach_cap_from_measurement``, whole tuning split: SR +1.1 points [-0.7, +3.0], SPL +0.8
    [+0.1, +1.5] (12 wins, 3 losses), seen-not-reached runs 5 -> 2 (benchmarks/RESULTS.md,
    session 6); False is the original cap."""
    approach_cap_from_measurement: bool = True
    """Count ``max_approach_steps`` from the step at which depth first measured the target, not
    from the detection. A target detected beyond the depth range is followed along its ray
    first; from a glimpse through a doorway that leg alone can take most of the cap (tuning
    split 9-1: a toilet first seen 12 m away, reached to 0.52 m at the 61st step of the approach
    and rejected there, the episode then ran out of steps). Each leg keeps the cap: the leg
    beyond range ends at the first measurement (or rejects an estimate reached without the
    target showing up in depth), so an approach takes at most twice ``max_approach_steps``
    (measured together with ``approach_cap_counts_progress``; False is the original cap)."""
    rejected_radius: float = 1.0
    """A detection within this distance (m) of a rejected candidate does not retrigger."""
    bump_motion: float = 0.01
    """A MOVE_FORWARD that moved the agent less than this (m) counts as a bump; the next forward
    move is replaced by one turn toward the path."""
    bump_sweep: bool = False
    """While following a path, a spot where a forward step bumped is left by the free heading
    nearest the path (:class:`r2f.planning.controller.BlockedHeadings`): forward at it, or turns
    toward it, headings that bumped there skipped. False: the bump rule alone (one turn toward
    the path before pushing again), which in a gap between two discrete headings turns back and
    forth until the stall recovery (dev_tune 104-0 and 104-1: 80-94-step goals spent on 0.3 m).
    Off here; on in the ``ours`` preset (tuning / validation splits: SR +1.1 [+0.0, +2.6] points
    on each, 6 successes made, none lost; SPL +0.8 [+0.1, +1.7] / +0.4 [-0.1, +1.2];
    benchmarks/RESULTS.md, session 12)."""
    no_goal_turns: int = 24
    """With no frontier left, look around for this many turns before terminating with STOP."""
    max_floor_frontier_points: int = 400
    """The 2D-frontier fallback considers at most this many frontier cells (evenly subsampled)."""
    min_floor_frontier_distance: float = 1.5
    """2D frontier cells closer than this (m) are ignored by the fallback: the floor right around
    the agent is below the camera's field of view and stays unknown."""
    max_planning_candidates: int = 8
    """At most this many candidate goals are tried (projection + planning) per selection."""
    distance_weight: float = 0.0
    """R2F: a region's utility is ``S_m - distance_weight * path_length`` (similarity units per
    metre); 0 is the paper's pure score ranking (ties to the nearer region). Measured with the
    label encoder on 60 ProcTHOR episodes (benchmarks/RESULTS.md): 0.02 gave SPL 0.532 against
    0.528, within noise, so the paper's rule stays the default."""

    def __post_init__(self) -> None:
        # Distances in metres (and the similarity-unit weights) must be finite and >= 0; NaN fails.
        for name in (
            "goal_snap_max", "min_goal_distance", "revisit_radius", "stop_distance", "accept_distance",
            "rejected_radius", "bump_motion", "min_floor_frontier_distance",
            "distance_weight", "hidden_centre_min_shift",
        ):  # fmt: skip
            value = getattr(self, name)
            if not 0.0 <= value < float("inf"):
                raise ValueError(f"PolicyConfig.{name} must be a finite number >= 0, got {value}")
        radius = self.precise_goal_radius
        if radius is not None and not 0.0 <= radius < float("inf"):
            raise ValueError(f"PolicyConfig.precise_goal_radius must be None or >= 0 m, got {radius}")
        if self.evidence_margin is not None and not 0.0 <= self.evidence_margin < float("inf"):
            raise ValueError(f"PolicyConfig.evidence_margin must be None or >= 0, got {self.evidence_margin}")
        for name in (
            "max_steps_per_goal", "replan_every", "max_stalls_per_goal", "max_approach_steps",
            "max_floor_frontier_points", "max_planning_candidates",
        ):  # fmt: skip
            if getattr(self, name) < 1:
                raise ValueError(f"PolicyConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.no_goal_turns < 0:
            raise ValueError(f"PolicyConfig.no_goal_turns must be >= 0, got {self.no_goal_turns}")
        if self.accept_distance < self.stop_distance:
            raise ValueError(
                f"PolicyConfig.accept_distance ({self.accept_distance}) must be >= stop_distance "
                f"({self.stop_distance}): a path end nearer than stop_distance is already a STOP"
            )


def authors_policy_config() -> PolicyConfig:
    """The released R2F code's policy constants (see ../shared/REFERENCE.md)."""
    return PolicyConfig(initial_spin=False, max_steps_per_goal=80, max_stalls_per_goal=2)
