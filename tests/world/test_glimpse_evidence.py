"""WorldConfig.glimpse_evidence: ray-frontier evidence gated at the encoder's own tau_g."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from r2f.mapping.ray_frontiers import RayFrontierConfig
from r2f.perception.label import LabelEncoder
from r2f.perception.text import MiniLMTextModel
from r2f.world.model import WorldConfig, WorldModel


@pytest.fixture(scope="module")
def encoder() -> LabelEncoder:
    return LabelEncoder(category_of={0: "Bed"}, text_model=MiniLMTextModel.shared())


def test_the_gate_is_the_encoders_detection_threshold(encoder: LabelEncoder) -> None:
    cfg = WorldConfig(ray_frontiers=RayFrontierConfig(pooling="max"), glimpse_evidence=True)
    world = WorldModel(cfg, encoder)
    gate = world.ray_frontiers.config.min_score
    tau_g = encoder.thresholds.tau_g
    assert gate is not None and gate < tau_g and np.nextafter(gate, np.inf) == tau_g
    # An explicit detector threshold moves the gate with it.
    world = WorldModel(dataclasses.replace(cfg, detector_tau_g=0.5), encoder)
    assert world.ray_frontiers.config.min_score == pytest.approx(0.5)


@pytest.mark.parametrize(
    "changes",
    [
        {"ray_frontiers": RayFrontierConfig(pooling="mean")},
        {"ray_frontiers": RayFrontierConfig(pooling="max"), "canonical_phrases": ("wall",)},
        {"ray_frontiers": RayFrontierConfig(pooling="max", min_score=0.1)},
    ],
)
def test_contradicting_settings_are_refused(encoder: LabelEncoder, changes: dict) -> None:
    with pytest.raises(ValueError, match="glimpse_evidence needs"):
        WorldModel(WorldConfig(glimpse_evidence=True, **changes), encoder)


def test_contradicting_settings_are_one_config_error_before_any_episode() -> None:
    from r2f.config import ConfigError, compose

    with pytest.raises(ConfigError, match="glimpse_evidence needs"):
        compose("paper", overrides=["agent.world.glimpse_evidence=true"])


def test_auto_relevancy_follows_the_encoders_feature_space(encoder: LabelEncoder) -> None:
    cfg = WorldConfig(ray_frontiers=RayFrontierConfig(pooling="max", relevancy="auto"))
    assert WorldModel(cfg, encoder).ray_frontiers.config.relevancy == "query"
    not_text = LabelEncoder(category_of={0: "Bed"}, text_model=MiniLMTextModel.shared())
    not_text.image_features_are_text = False  # stands in for a dense VLM encoder
    assert WorldModel(cfg, not_text).ray_frontiers.config.relevancy == "ray"
