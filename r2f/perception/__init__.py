"""Dense language-aligned perception: the DenseEncoder seam and its encoders.

* :class:`~r2f.perception.base.DenseEncoder` — ``encode_image(obs) -> FeatureMap``
  (h, w, D unit-norm), ``encode_text(list[str]) -> (n, D)``, ``dim``, ``name``,
  ``thresholds``.
* :func:`make_encoder` — ``"label"`` (ground-truth semantic ids -> MiniLM text
  embeddings), ``"naradio"`` (RADIO v2.5 + neighbourhood attention + SigLIP
  adaptor), ``"naclip"`` (open_clip CLIP + neighbourhood attention).

Importing this package does not import torch; the encoders' modules do.
"""

from r2f.perception.base import (
    ENCODER_NAMES,
    DenseEncoder,
    EncoderThresholds,
    WeightsUnavailableError,
    make_encoder,
)
from r2f.perception.presets import (
    LABEL_MINILM_THRESHOLDS,
    NACLIP_THRESHOLDS,
    NARADIO_THRESHOLDS,
    PRESETS,
)

__all__ = [
    "ENCODER_NAMES",
    "LABEL_MINILM_THRESHOLDS",
    "NACLIP_THRESHOLDS",
    "NARADIO_THRESHOLDS",
    "PRESETS",
    "DenseEncoder",
    "EncoderThresholds",
    "WeightsUnavailableError",
    "make_encoder",
]
