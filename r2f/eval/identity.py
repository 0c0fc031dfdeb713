"""What makes two evaluation runs "the same run": the resume key.

A run folder may be resumed only by a run with the same identity (stored in
``run.json``) and, record by record, the same episode content:

* :func:`run_identity`: the resolved configuration of the episode runner, the
  SHA-256 of the episode file and the code version;
* :func:`code_version`: the package version and a hash of the package's source
  files (any code edit is a new run: a record's result may depend on it);
* :func:`episode_fingerprint`: a hash of one episode's own content, stored in
  each record, so that a changed episode under an old id is never reused.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import r2f
from r2f.eval.episodes import episode_files
from r2f.types import Episode

__all__ = ["code_version", "episode_fingerprint", "file_sha256", "run_identity"]


def _jsonable(v: Any) -> Any:
    if isinstance(v, np.ndarray):
        return _jsonable(v.tolist())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, Mapping):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_jsonable(x) for x in v]
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    return v


def _sha256_json(v: Any) -> str:
    return hashlib.sha256(json.dumps(_jsonable(v), sort_keys=True).encode()).hexdigest()


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes; of a folder of episode files (``content/``), of their names
    and hashes."""
    if Path(path).is_dir():
        files = episode_files(Path(path))
        return _sha256_json([[f.name, file_sha256(f)] for f in files])
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(functools.partial(f.read, 1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@functools.lru_cache(maxsize=1)
def code_version() -> dict[str, str]:
    """``{"r2f": version, "source_sha256": hash of every package source file}``."""
    root = Path(r2f.__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.suffix in (".py", ".json", ".txt", ".csv") and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0")
            h.update(p.read_bytes() + b"\0")
    return {"r2f": r2f.__version__, "source_sha256": h.hexdigest()}


def episode_fingerprint(episode: Episode) -> str:
    """SHA-256 of an episode's content (every field, goals and info included)."""
    return _sha256_json(dataclasses.asdict(episode))


def run_identity(
    config: Any, episodes_file: str | os.PathLike[str], episodes: Sequence[Episode]
) -> dict[str, Any]:
    """The resume key of a CLI evaluation (stored in ``run.json``; a rerun must match it).

    Args:
        config: the run's resolved :class:`r2f.config.ExperimentConfig` (every key, the file
            paths made absolute) is the configuration part.
        episodes_file: the episode file (its bytes are hashed).
        episodes: every episode of the file (not only a ``--limit`` prefix, so that
            a larger ``--limit`` resumes the same run); their number is part of the key.
    """
    tree = dataclasses.asdict(config)
    run = dict(tree["run"])
    for k in ("limit", "episode_ids"):  # which episodes run now; each record is checked on its own
        run.pop(k, None)
    for k in ("episodes", "scenes_dir"):  # the same files under another spelling are the same run
        if run.get(k) is not None:
            run[k] = str(Path(run[k]).resolve())
    tree["run"] = run
    return {
        "config": _jsonable(tree),
        "episodes_file_sha256": file_sha256(episodes_file),
        "episodes_in_file": len(episodes),
        "code_version": code_version(),
    }
