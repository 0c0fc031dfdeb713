"""Evaluation: episode files, metrics, episode generation, the resumable runner, reports.

* :mod:`r2f.eval.episodes`: Habitat ObjectNav / VLN-Game episode files (``.json[.gz]``).
* :mod:`r2f.eval.metrics`: success, SPL, path length, distance to goal, the
  per-episode :class:`~r2f.eval.metrics.EpisodeMetrics` accumulator.
* :mod:`r2f.eval.generate`: ObjectNav and VLN episode generation on houses.
* :mod:`r2f.eval.runner`: :func:`~r2f.eval.runner.run_evaluation` (resumable, process pool).
* :mod:`r2f.eval.report`: ``summary.json`` aggregation and the per-category table.
"""
