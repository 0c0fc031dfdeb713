"""TargetEstimate following the strongest sighting (TargetConfig.strongest_evidence)."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.world.detector import Detection
from r2f.world.target import TargetConfig, TargetEstimate

TAU = 0.723  # the label encoder's tau_g
CAM = np.array([0.0, 1.25, 0.0])
FORWARD = np.array([0.0, 0.0, 1.0])


def _det(score: float, point: list[float] | None) -> Detection:
    """A hit of ``score``: measured at ``point``, or beyond range (3.5 m straight ahead)."""
    measured = point is not None
    p = np.array(point, dtype=np.float64) if measured else None
    return Detection(
        score=score, consecutive=3, fired=True, goal_point=p, pixel=(0.0, 0.0), patch=(0, 0),
        direction=FORWARD, distance=float(np.linalg.norm(p - CAM)) if p is not None else 3.5,
        depth_valid=measured, camera_position=CAM,
        target_points=p[None] if p is not None else np.zeros((0, 3)), tau_g=TAU,
    )


def _start(cfg: TargetConfig, first: Detection) -> TargetEstimate:
    est = TargetEstimate(cfg)
    est.begin(first.estimated_point(), first.depth_valid)
    est.refine(first)
    return est


NEAR = [0.3, 0.5, 1.8]  # a near surface under a half-covered patch of the far target
FAR_RAY = (CAM + 3.5 * FORWARD).tolist()


def test_a_stronger_sighting_beyond_range_takes_the_approach_off_a_weak_measured_patch():
    est = _start(TargetConfig(strongest_evidence=0.5), _det(0.737, NEAR))
    assert est.measured and np.allclose(est.point, NEAR)
    est.refine(_det(0.965, None))  # the fully covered target, beyond range
    assert not est.measured and np.allclose(est.point, FAR_RAY)
    # The weak near patch again: below tau + 0.5 (best - tau) = 0.844, it does not re-anchor.
    est.refine(_det(0.74, NEAR))
    assert not est.measured and np.allclose(est.point, FAR_RAY)
    # The target itself enters depth range: measured there.
    target = [0.0, 0.5, 4.2]
    est.refine(_det(0.96, target))
    assert est.measured and np.allclose(est.point, target)


def test_without_the_rule_the_weak_measured_patch_stays_the_target():
    est = _start(TargetConfig(strongest_evidence=None), _det(0.737, NEAR))
    est.refine(_det(0.965, None))
    est.refine(_det(0.74, NEAR))
    assert est.measured and np.allclose(est.point, NEAR)


@pytest.mark.parametrize("f", [0.0, 0.5, 1.0])
def test_an_equally_strong_sighting_beyond_range_does_not_pull_the_target(f):
    """Dining chairs: the next chair beyond range scores as high as the measured one; the
    approach stays on the measured chair."""
    chair = [0.5, 0.5, 2.0]
    est = _start(TargetConfig(strongest_evidence=f), _det(1.0, chair))
    est.refine(_det(1.0, None))
    assert est.measured and np.allclose(est.point, chair)


def test_the_rule_is_scaled_between_tau_g_and_the_best_score():
    est = _start(TargetConfig(strongest_evidence=0.5), _det(0.9, [0.0, 0.5, 2.0]))
    # 0.9 is the best so far: the bar is 0.723 + 0.5 * (0.9 - 0.723) = 0.8115.
    est.refine(_det(0.81, [1.0, 0.5, 2.0]))
    assert np.allclose(est.anchor, [0.0, 0.5, 2.0])
    est.refine(_det(0.82, [1.0, 0.5, 2.0]))
    assert np.allclose(est.anchor, [1.0, 0.5, 2.0])
