"""Seeded RADIO v2.5-B checkpoints in the published layout, written once per test session."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def radio_b_checkpoint(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A seeded random RADIO v2.5-B ``radio-v2.5-b_half.pth.tar`` (seed 0), as RADIO's hub code reads it."""
    from r2f.testing.radio import write_radio_checkpoint

    return write_radio_checkpoint(tmp_path_factory.mktemp("radio-b") / "radio-v2.5-b_half.pth.tar", seed=0)
