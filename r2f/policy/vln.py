"""R2F-VLN's settings beyond R2F's (the policy: :mod:`r2f.policy.landmark_check`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from r2f.checks import Checked, ranged
from r2f.language.variants import VariantConfig
from r2f.policy.verification import LandmarkMapConfig, VerificationConfig


@dataclass
class VLNConfig(Checked):
    """R2F-VLN settings beyond R2F's."""

    verification: VerificationConfig = field(default_factory=VerificationConfig)
    """Verification rule and sweep; ``tau_l`` (below) overrides its threshold when set."""
    variants: VariantConfig = field(default_factory=VariantConfig)
    """WordNet variant generation; ``tau_syn`` (below) overrides its threshold when set."""
    tau_l: float | None = ranged(None, ge=-1.0, le=1.0)
    """Landmark threshold; None takes the encoder's calibrated value (paper: 0.11 in SigLIP space)."""
    tau_syn: float | None = ranged(None, ge=-1.0, le=1.0)
    """Synonym threshold; None takes the encoder's calibrated value (paper: 0.60 in SigLIP space)."""
    room_prior: bool = False
    """Use R2F's room-prior tier (``PolicyConfig.room_prior``, on in the ``ours`` preset) in R2F-VLN
    too. Off: it gained nothing on the VLN tuning split (benchmarks/RESULTS.md, "Tried and not
    adopted"): every VLN target has a same-category distractor, usually in a room of the same
    type, and the instruction's landmarks, not the room type, say which instance is meant."""
    final_leg: bool = False
    """Take the last leg before STOP (``PolicyConfig.final_leg``, on in the ``ours`` preset) in
    R2F-VLN too. Off: R2F-VLN stops at a candidate before its landmarks are verified, and a leg
    beside a distractor that verification then rejects only moves the agent (it cost SR on the
    VLN tuning split)."""
    keep_instance: bool = False
    """Keep the approach anchor on its instance (``TargetConfig.keep_instance``, on in the ``ours``
    preset) in R2F-VLN too. Off: the instruction names one of several instances, and the anchor
    held on the first one seen is not the one its landmarks single out (it cost SR on the VLN
    tuning split)."""
    verify: bool = True
    """False: parse the instruction (target phrase drives scoring and detection) but never verify
    landmarks; this is what ``--policy r2f`` runs on VLN episodes (the paper's ablation)."""
    verify_at_detection: bool = False
    """True: sweep for landmarks where the detector fires, then approach (the paper). False
    (default): approach at once, accumulating landmark evidence on every frame of the approach,
    and sweep at the target before STOP: landmarks seen from afar and from close by both count."""
    landmark_weight: float = ranged(0.0, ge=0.0, le=1e3)
    """Frontier score bonus per unit of mean landmark similarity (paper: none, 0; the authors' code
    adds 0.3 x the mean over landmarks of each landmark's best bin similarity)."""
    spatial: bool = True
    """Verify with the landmark map (module docstring): a landmark counts only when seen within
    ``landmark_map.relation_radius`` of the candidate. False: the sweep's frames decide (paper)."""
    landmark_map: LandmarkMapConfig = field(default_factory=LandmarkMapConfig)
    """Radius of the proximity relations and the map's resolution."""
    look_around_turns: int = ranged(24, ge=0, le=10**4)
    """Spatial verification: a candidate the sweep does not confirm gets this many more turns on
    the spot (24 x 15 deg = a full turn) before it is rejected; 0 rejects after the sweep."""
    max_visits: int = ranged(2, ge=1, le=10**4)
    """Spatial verification: an instance is approached at most this many times (the first visit
    and retries after new landmark evidence)."""
    spatial_tau_l_scale: float = ranged(0.9, gt=0.0, le=10.0)
    """Spatial verification counts a landmark patch at or above ``spatial_tau_l_scale * tau_l``:
    the proximity test already rules out most look-alikes elsewhere, and label texts differ from
    instruction words ("plant" ~ "house plant" 0.726, "shelf" ~ "shelving unit" 0.690 in
    all-MiniLM-L6-v2 space, both under the label encoder's tau_l 0.758; 0.9 x 0.758 = 0.682;
    pairs still below it: "tv" ~ "tv stand" 0.629, "decor" ~ "table top decor" 0.619). In SigLIP
    space 0.9 x 0.11 = 0.099 is the authors' code's 0.10."""
    min_valid_depth_fraction: float = ranged(0.5, ge=0.0, le=1.0)
    """A patch enters the landmark map only when this fraction of its pixels has in-range depth
    (a patch on a far object's edge must not put the landmark on the wall behind it)."""
    strong_landmark_to_stop: bool = True
    """Spatial verification: stop at a confirmed instance only when its support is *strong*: at
    least one landmark at or above the full ``tau_l`` (not only the spatial threshold
    ``spatial_tau_l_scale * tau_l``), or at least two landmarks above the spatial threshold. An
    instance supported only weakly gets the sweep and the look-around (the real landmark may show
    up close by) and is then set aside as *tentative*: exploration goes on, and the agent goes back
    to the best tentative instance only when no frontier is left. Why: the wrong stops traced were
    mostly at weak support (look-alike landmark words scoring just under ``tau_l``), while nearly
    every instruction has a landmark word whose variants reach ``tau_l`` on the landmark's own
    label. On by default with the three rules below, which together cut false-positive stops on
    the VLN tuning split (benchmarks/RESULTS.md); False and the others off (``revisit_spacing``
    0) give the earlier verification."""
    prefer_more_target_voxels: bool = True
    """Spatial verification: among instances the landmark map supports equally (the same ranking
    key), the one with more target voxels goes first (without it, the most recently seen one):
    an instance of 1-3 voxels is mostly a patch that only resembles the target (a blend at an
    object's edge), and next to a landmark it ties with the real instance beside it."""
    inspect_weak_landmarks: bool = True
    """With ``strong_landmark_to_stop``: before an instance with only weak support is set aside,
    the agent walks to its best weak landmark sighting (a look from closer: a small object blended
    into a patch at a distance is a patch of its own up close, scoring its own label) and then
    goes back to the instance if the support has become strong there, else sets it aside. Once
    per instance."""
    revisit_spacing: float = ranged(1.5, ge=0.0, le=100.0)
    """Spatial verification, step economy (m): no look-around within this planar distance of a
    spot where one was already done (it would see the same surroundings), and a detected
    instance that the map does not support and whose centroid lies within this distance of such a
    spot is not approached (it is set aside as rejected at the current evidence, so a landmark
    seen later around it still brings it back, like any rejection): the chairs of a dining set,
    0.6-0.7 m apart, are not visited one by one when the landmark is known to be absent around
    them. 0 turns it off. 1.5: the chairs around one table, measured from where the agent stood
    (with 1.0 chairs 1.55 m from the spot were still revisited)."""
