"""Zero-shot room-type channel for encoders without one: each patch's most similar room prompt.

Dense VLM features of a bathroom's floor and walls carry "bathroom" (the reason R2F's
room-prior tier exists, :mod:`r2f.world.room_prior`). An encoder that has no room-type channel of
its own (NA-RADIO, NACLIP) gets one here: every patch feature is compared with the text
embeddings of one prompt per room type ("a photo of a bathroom"), and the patch takes the room
whose prompt is most similar when that similarity beats the runner-up by ``margin``; otherwise
-1 (no room). The label encoder has its own channel from the scene's annotations
(:attr:`r2f.perception.label.LabelEncoderConfig.room_channel`) and does not use this.

Not measured with real weights (none on the development machine): ``margin`` is a setting to
calibrate per encoder, like the encoder thresholds.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from r2f.checks import Checked, ranged
from r2f.perception.label import PROCTHOR_ROOM_TYPES, category_text
from r2f.types import FeatureMap

__all__ = ["RoomClassifierConfig", "ZeroShotRoomClassifier"]


@dataclass
class RoomClassifierConfig(Checked):
    """Settings of :class:`ZeroShotRoomClassifier`."""

    room_types: tuple[str, ...] = PROCTHOR_ROOM_TYPES
    """Room types of the channel (ProcTHOR ``roomType``; the label encoder's default too)."""
    prompt: str = "a photo of a {room}"
    """Text embedded per room type; ``{room}`` becomes its words ("living room")."""
    margin: float = ranged(0.0, ge=0.0, le=2.0)
    """A patch takes its best room only when that prompt's cosine similarity exceeds the runner-up's
    by more than this (encoder similarity units; 0 = plain argmax, exact ties give no room)."""

    def check(self) -> None:
        if not self.room_types or len(set(self.room_types)) != len(self.room_types):
            raise ValueError(
                f"RoomClassifierConfig.room_types must be distinct and non-empty, got {self.room_types}"
            )
        if "{room}" not in self.prompt:
            raise ValueError(f"RoomClassifierConfig.prompt must contain '{{room}}', got {self.prompt!r}")


class ZeroShotRoomClassifier:
    """Adds a room-type channel to feature maps (see the module docstring).

    Args:
        encode_text: the encoder's text embedding (texts -> (n, D) unit rows).
        config: settings.
    """

    def __init__(
        self,
        encode_text: Callable[[list[str]], NDArray[np.float32]],
        config: RoomClassifierConfig | None = None,
    ) -> None:
        self.config = config or RoomClassifierConfig()
        texts = [self.config.prompt.format(room=category_text(r)) for r in self.config.room_types]
        self.prompts = texts
        self._embeddings = np.asarray(encode_text(texts), dtype=np.float32)  # (R, D)

    @property
    def room_types(self) -> Sequence[str]:
        return self.config.room_types

    def classify(self, features: NDArray[np.float32]) -> NDArray[np.int16]:
        """Room-type index (h, w) int16 of each patch of ``features`` (h, w, D) unit rows; -1 where
        no prompt wins by ``margin``."""
        h, w, d = features.shape
        if d != self._embeddings.shape[1]:
            raise ValueError(f"features have D = {d}, the room prompts {self._embeddings.shape[1]}")
        sims = features.reshape(-1, d) @ self._embeddings.T  # (h*w, R)
        if sims.shape[1] == 1:
            best = np.zeros(len(sims), dtype=np.int64)
            lead = np.full(len(sims), np.inf)
        else:
            top2 = np.partition(sims, sims.shape[1] - 2, axis=1)[:, -2:]
            best = np.argmax(sims, axis=1)
            lead = top2[:, 1] - top2[:, 0]
        out = np.where(lead > self.config.margin, best, -1)
        return out.astype(np.int16).reshape(h, w)

    def add_channel(self, feature_map: FeatureMap) -> FeatureMap:
        """``feature_map`` with its room-type channel (an existing channel is kept)."""
        if feature_map.room_ids is not None:
            return feature_map
        return FeatureMap(
            feature_map.features,
            feature_map.image_height,
            feature_map.image_width,
            room_ids=self.classify(feature_map.features),
            room_types=tuple(self.config.room_types),
        )
