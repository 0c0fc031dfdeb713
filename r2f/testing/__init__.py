"""Shared fixtures for tests and benchmarks; never imported by run-time code.

* :mod:`r2f.testing.radio`: seeded random-weight files in RADIO's and open_clip's published
  layouts (RADIO checkpoint, open_clip weights and tokenizer files in a Hugging Face cache),
  read through r2f's real loader.
* :mod:`r2f.testing.clip`: a tiny open_clip ``CLIP`` (real classes, random weights).
* :mod:`r2f.testing.instructions`: the instruction table of the parser tests and benchmarks.

Import the submodules directly: this package imports nothing, so the instruction table does
not pull in torch.
"""
