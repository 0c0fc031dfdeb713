"""R2F-VLN's verification inside the state machine, with the real parser, WordNet and text model."""

from __future__ import annotations

import numpy as np
import pytest

from r2f.language.query import understand_query
from r2f.perception.label import LabelEncoder
from r2f.policy.config import PolicyConfig
from r2f.policy.landmark_check import r2f_vln_policy
from r2f.policy.types import Mode
from r2f.policy.vln import VLNConfig
from r2f.types import Action, FeatureMap
from tests.policy.test_state_machine import FakeDetection, FakeWorld, Kinematics, StraightLinePlanner, run


class _Detector:
    def reset(self) -> None:
        pass


@pytest.fixture(scope="module")
def encoder() -> LabelEncoder:
    return LabelEncoder()


def _world_seeing(encoder: LabelEncoder, text: str) -> FakeWorld:
    world = FakeWorld({0: np.array([0.0, 0.0, -8.0])})
    world.detector = _Detector()  # type: ignore[attr-defined]
    emb = encoder.encode_text([text])[0]
    world.features = FeatureMap(np.broadcast_to(emb, (3, 4, emb.shape[0])).copy(), 48, 64)
    return world


@pytest.mark.parametrize(("seen", "confirmed"), [("lamp", True), ("sofa", False)])
def test_landmarks_are_verified_at_the_target(encoder: LabelEncoder, seen: str, confirmed: bool) -> None:
    # The sweep's frames decide here (the paper's verification); the spatial one has its own tests.
    policy = r2f_vln_policy(
        StraightLinePlanner(), encoder, PolicyConfig(initial_spin=False), vln_config=VLNConfig(spatial=False)
    )
    query = understand_query("the bed near the lamp", instruction=True)
    policy.reset(query)
    assert query.forms == ("bed",)
    assert query.instruction is not None and query.instruction.landmark_texts == ["lamp"]
    world = _world_seeing(encoder, seen)
    kin = Kinematics()
    target = np.array([0.0, 0.5, -2.0])
    world.detection = FakeDetection(score=0.9, fired=True, hit=True, point=target)
    actions = run(policy, world, kin, 60)
    sweep = policy.verification.verifier.sweep_plan()
    assert policy.verification.verifications, "the sweep ran at the target"
    n = len(sweep)
    assert any(actions[i : i + n] == sweep for i in range(len(actions) - n + 1))
    if confirmed:
        assert actions[-1] is Action.STOP
        assert policy.trace.stop_reason.endswith("landmarks verified")
        assert policy.verification.verifications[-1].confirmed
    else:
        assert not policy.verification.verifications[0].confirmed
        assert any(np.allclose(q, target) for q in policy.approach.rejected)
        assert policy.mode is not Mode.DONE or policy.trace.stop_reason == "no frontier left"


@pytest.mark.parametrize("vln_keep", [False, True])
def test_r2f_vln_keeps_the_instance_only_when_asked(encoder: LabelEncoder, vln_keep: bool) -> None:
    """The instruction names one of several instances: R2F-VLN lets the anchor move to another
    unless VLNConfig.keep_instance (its policy config and its target estimate both say so)."""
    from r2f.world.target import TargetConfig

    cfg = PolicyConfig(initial_spin=False, target=TargetConfig(keep_instance=True))
    policy = r2f_vln_policy(StraightLinePlanner(), encoder, cfg, vln_config=VLNConfig(keep_instance=vln_keep))
    policy.reset(understand_query("the chair near the lamp", instruction=True))
    assert policy.config.target.keep_instance is vln_keep
    assert policy.approach.target.config.keep_instance is vln_keep
