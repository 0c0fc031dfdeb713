"""Per-encoder calibrated thresholds (detector tau_g, VLN landmark tau_l, synonym tau_syn).

Similarity ranges differ per embedding space, so each encoder carries its own
:class:`~r2f.perception.base.EncoderThresholds`.
"""

from __future__ import annotations

from r2f.perception.base import EncoderThresholds

NARADIO_THRESHOLDS = EncoderThresholds(
    tau_g=0.14,
    tau_l=0.11,
    tau_syn=0.60,
    source="R2F paper Sec. III-D (NA-RADIO, SigLIP space)",
)
"""SigLIP-space values from the paper: informative patch/text similarities lie in [-0.10, 0.15]."""

NACLIP_THRESHOLDS = EncoderThresholds(
    tau_g=0.14,
    tau_l=0.11,
    tau_syn=0.60,
    source="uncalibrated: SigLIP values reused; CLIP ViT-B/16 similarities lie in another range, "
    "calibrate with real weights before trusting detections",
)
"""Placeholder: not measured (no CLIP weights on the development machines)."""

LABEL_MINILM_THRESHOLDS = EncoderThresholds(
    tau_g=0.7,
    tau_l=0.7,
    tau_syn=0.6,
    source="placeholder",
)
"""Label encoder (all-MiniLM-L6-v2 text space). To be measured."""

PRESETS: dict[str, EncoderThresholds] = {
    "naradio": NARADIO_THRESHOLDS,
    "naclip": NACLIP_THRESHOLDS,
    "label": LABEL_MINILM_THRESHOLDS,
}
"""Thresholds by encoder name."""
