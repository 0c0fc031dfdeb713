"""The encoder registry: names, constructors, and a readiness check before any work starts.

* :data:`ENCODER_NAMES` — ``"label"`` (ground-truth semantic ids -> MiniLM text
  embeddings, the default), ``"naradio"`` (RADIO v2.5 + neighbourhood attention
  + SigLIP adaptor), ``"naclip"`` (open_clip CLIP + neighbourhood attention).
* :func:`make_encoder` builds one by name (aliases: ``na-radio``, ``radio``,
  ``na-clip``, ``clip``).
* :func:`check_encoder_ready` raises at once, before an evaluation starts, when
  an encoder's weights or packages are missing, with a message naming the fix.
  It looks at files (NA-RADIO's checkpoint is read tensors-only, memory-mapped,
  to catch a truncated file, another version or a missing adaptor), so it costs
  about a second.

Importing this module imports neither torch nor the model libraries.
"""

from __future__ import annotations

from typing import Any

from r2f.perception.base import DenseEncoder

ENCODER_NAMES = ("label", "naradio", "naclip")
"""Encoder names accepted by :func:`make_encoder` and ``r2f eval --encoder``."""

_ALIASES = {"na-radio": "naradio", "radio": "naradio", "na-clip": "naclip", "clip": "naclip"}


def canonical_name(name: str) -> str:
    """The registry name of ``name`` (case, ``_``/``-`` and aliases folded).

    Raises:
        ValueError: unknown name.
    """
    key = name.strip().lower().replace("_", "-")
    key = _ALIASES.get(key, key)
    if key not in ENCODER_NAMES:
        raise ValueError(f"unknown encoder {name!r}; choose one of {', '.join(ENCODER_NAMES)}")
    return key


def make_encoder(name: str, **kwargs: Any) -> DenseEncoder:
    """Build an encoder by name: "label", "naradio" or "naclip".

    Keyword arguments go to the encoder's constructor (e.g. ``config=``,
    ``category_of=`` for "label", ``model=`` for the ViT encoders).

    Raises:
        ValueError: unknown name.
        WeightsUnavailableError: real weights requested but not on this machine.
    """
    key = canonical_name(name)
    if key == "label":
        from r2f.perception.label import LabelEncoder

        return LabelEncoder(**kwargs)
    if key == "naradio":
        from r2f.perception.naradio import NARadioEncoder

        return NARadioEncoder(**kwargs)
    from r2f.perception.naclip import NAClipEncoder

    return NAClipEncoder(**kwargs)


def check_encoder_ready(name: str, config: Any = None) -> None:
    """Raise unless encoder ``name`` can be built on this machine (files read, nothing loaded).

    The label encoder needs nothing beyond the installed packages. The ViT
    encoders need their pretrained weights in the local caches (``r2f weights
    list`` shows where); ``config`` is the encoder's config dataclass (default
    settings when ``None``).

    Raises:
        ValueError: unknown name.
        WeightsUnavailableError: a file or package is missing; the message names
            what and how to get it (also a ``ValueError``, so option validation
            reports it like any bad option value).
    """
    key = canonical_name(name)
    if key == "naradio":
        from r2f.perception.naradio import NARadioConfig, verify_radio_checkpoint

        verify_radio_checkpoint(config or NARadioConfig())
    elif key == "naclip":
        from r2f.perception.naclip import NAClipConfig, check_open_clip_weights

        check_open_clip_weights(config or NAClipConfig())
