"""Cosine similarity of features with a query given as one or several text embeddings.

A query may have several forms (its phrase, its bare name, another spelling; see
:mod:`r2f.language.targets`); everything that scores features against a query —
the goal detector, ray-frontier region scores, the value map — takes the best
form, so one function defines it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray


def query_matrix(query: NDArray[np.floating[Any]], dim: int | None = None) -> NDArray[np.float64]:
    """Unit rows (K, D) of a query embedding (D,) or forms (K, D).

    Raises ``ValueError`` for an empty query, a non-finite one, or one whose dimension is not
    ``dim`` (when given).
    """
    q = np.asarray(query, dtype=np.float64)
    q = q.reshape(1, -1) if q.ndim == 1 else q
    if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] == 0:
        raise ValueError(f"query embedding must be (D,) or (K, D) with K, D >= 1, got {np.shape(query)}")
    if dim is not None and q.shape[1] != dim:
        raise ValueError(f"query dimension {q.shape[1]} != feature dimension {dim}")
    if not np.all(np.isfinite(q)):
        raise ValueError("query embedding has non-finite values")
    return q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)


def max_similarity(
    features: NDArray[np.floating[Any]], query: NDArray[np.floating[Any]]
) -> NDArray[np.float32]:
    """Best dot product over the query's forms: features (..., D), query (D,) or (K, D) -> (...).

    The features are used as given (unit-norm feature maps give cosine similarities); the query
    rows are normalised here.
    """
    f = np.asarray(features)
    q = query_matrix(query, f.shape[-1]).astype(f.dtype if f.dtype == np.float64 else np.float32)
    if q.shape[0] == 1:
        return np.asarray(f @ q[0], dtype=np.float32)
    return np.asarray((f @ q.T).max(axis=-1), dtype=np.float32)
