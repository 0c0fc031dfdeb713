"""Resumable evaluation over a list of episodes, locally or with a process pool.

Output folder layout:

* ``episodes.jsonl``: one JSON record per finished episode, appended,
  flushed and fsync'd after each. A rerun reads it, skips finished episodes
  (keyed by ``(scene_id, episode_id)``), drops a truncated last line left by a
  crash, and never writes an episode twice.
* ``run.json``: the run's identity (task, policy, encoder, the code version
  and the caller's ``run_info``, for the CLI :func:`r2f.eval.identity.run_identity`);
  a rerun with any other value into the same folder is refused
  (:class:`ResumeMismatchError`), and so are records without a readable
  ``run.json``. Each record also carries ``episode_sha256``
  (:func:`r2f.eval.identity.episode_fingerprint`): a record whose episode changed
  is refused too.
* ``.r2f-lock``: held while a run writes the folder (:mod:`r2f.eval.lock`).
* ``summary.json``: :func:`r2f.eval.report.summarize` of the records of the
  given episodes, rewritten atomically at the end, and on SIGINT / SIGTERM for
  the episodes finished so far (``"complete": false``).

Shutdown: SIGINT and SIGTERM during :func:`run_evaluation` kill the workers at
once, keep every finished record, write the summary and raise
:class:`EvaluationInterrupted`. Workers ignore SIGINT (the parent decides) and
die with the parent: ``PR_SET_PDEATHSIG`` on Linux, and a thread that watches
the parent PID elsewhere (and as a back-up). An episode run inline (one worker)
that the signal interrupts gets no record, also when a compiled kernel wraps
the stop in a ``SystemError``: a resumed run runs it again.

``run_episode`` is any callable ``Episode -> dict`` (the record). With
``workers > 1`` it is pickled once into every worker process (``spawn``
start method); wrap a factory in :class:`PerProcess` so that each worker
builds its own simulator and agent on its first episode.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import ctypes
import json
import logging
import math
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from r2f.eval.identity import code_version, episode_fingerprint
from r2f.eval.lock import RunLock
from r2f.eval.progress import Progress
from r2f.eval.report import print_table, summarize
from r2f.eval.threads import limit_threads, threads_per_worker
from r2f.files import atomic_write
from r2f.types import Episode

log = logging.getLogger(__name__)

__all__ = [
    "BACKENDS",
    "EPISODES_FILE",
    "RUN_FILE",
    "SUMMARY_FILE",
    "EpisodeRecord",
    "EvaluationInterrupted",
    "PerProcess",
    "ResumeMismatchError",
    "read_records",
    "record_key",
    "run_evaluation",
]

EPISODES_FILE = "episodes.jsonl"
SUMMARY_FILE = "summary.json"
RUN_FILE = "run.json"
RUN_FORMAT = 2
"""Version of the ``run.json`` layout (2: the full identity, per-record episode hashes)."""
BACKENDS = ("local", "ray")
MAX_CRASHES_IN_A_ROW = 3
"""Isolated reruns that kill their worker this many times in a row abort the run."""
PARENT_POLL_S = 0.5
"""How often a worker's watcher thread checks that its parent is still alive (s)."""


@dataclass
class CrashesInARow:
    """Episodes in a row that killed their worker: at :data:`MAX_CRASHES_IN_A_ROW` the runner
    itself is probably broken and the run aborts (shared by the local pool and the Ray loop)."""

    victim: str
    """What the episodes killed ("their worker process", "their Ray actor")."""
    hint: str
    """How to see the underlying error."""
    count: int = 0

    def finished(self) -> None:
        """An episode finished normally."""
        self.count = 0

    def crashed(self) -> None:
        """An episode killed its worker; raises ``RuntimeError`` at the limit."""
        self.count += 1
        if self.count >= MAX_CRASHES_IN_A_ROW:
            raise RuntimeError(
                f"{self.count} episodes in a row killed {self.victim}; the runner "
                f"itself is probably broken ({self.hint})"
            ) from None


class ResumeMismatchError(ValueError):
    """The output folder holds results of a run with another identity."""


class EvaluationInterrupted(KeyboardInterrupt):
    """SIGINT / SIGTERM stopped :func:`run_evaluation`; finished records and the summary are kept.

    Attributes:
        signal_name: ``"SIGINT"``, ``"SIGTERM"`` (or ``"KeyboardInterrupt"``).
        finished: episodes with a record in the folder.
        total: episodes of the run.
        summary: the summary written for the finished episodes.
    """

    def __init__(self, signal_name: str, finished: int, total: int, summary: dict[str, Any]) -> None:
        super().__init__(f"{signal_name}: stopped after {finished} of {total} episodes")
        self.signal_name = signal_name
        self.finished = finished
        self.total = total
        self.summary = summary


class _Stop(BaseException):
    """Raised in the main thread by the SIGINT / SIGTERM handler (not an ``Exception``: the
    per-episode error handling must not swallow it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


EpisodeRecord = dict[str, Any]
RunEpisode = Callable[[Episode], Mapping[str, Any]]


class PerProcess:
    """Picklable episode runner that builds the real one once per process.

    Args:
        factory: picklable zero-argument callable (a module-level function or a
            ``functools.partial`` of one) returning ``Episode -> record`` (for
            instance a closure over a freshly built simulator and agent).
    """

    def __init__(self, factory: Callable[[], RunEpisode]) -> None:
        self.factory = factory
        self._fn: RunEpisode | None = None

    def __call__(self, episode: Episode) -> Mapping[str, Any]:
        warmup_s = None
        if self._fn is None:
            self._fn = self.factory()
            warm_up = getattr(self._fn, "warm_up", None)
            if callable(warm_up):  # one-time loads stay off the first episode's clock
                warmup_s = float(warm_up(episode))
                log.info("warm-up before the first episode of this process: %.1f s", warmup_s)
        record = self._fn(episode)
        return record if warmup_s is None else {**record, "warmup_s": warmup_s}

    def __getstate__(self) -> dict[str, Any]:
        return {"factory": self.factory, "_fn": None}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.factory = state["factory"]
        self._fn = None


def record_key(scene_id: Any, episode_id: Any) -> tuple[str, str]:
    """Resume key of an episode / record."""
    return str(scene_id), str(episode_id)


def _clean(v: Any) -> Any:
    """JSON-ready copy: numpy to Python, non-finite floats to ``None``."""
    if isinstance(v, np.ndarray):
        return _clean(v.tolist())
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_clean(x) for x in v]
    return v


def _base_record(episode: Episode) -> EpisodeRecord:
    return {
        "episode_id": episode.episode_id,
        "scene_id": episode.scene_id,
        "object_category": episode.object_category,
    }


def _error_record(episode: Episode, error: str, tb: str | None = None) -> EpisodeRecord:
    rec = _base_record(episode)
    rec.update({"success": False, "spl": 0.0, "error": error, "outcome": "error"})
    if tb:
        rec["traceback"] = tb
    return rec


def _stop_in(error: BaseException) -> _Stop | None:
    """The :class:`_Stop` in ``error``'s chain of causes and contexts, if any."""
    seen: set[int] = set()
    cur: BaseException | None = error
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, _Stop):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


def _run_one(run_episode: RunEpisode, episode: Episode) -> EpisodeRecord:
    """Run one episode, turning an exception into an error record."""
    t0 = time.perf_counter()
    try:
        out = run_episode(episode)
        if not isinstance(out, Mapping):
            raise TypeError(f"run_episode returned {type(out).__name__}, expected a dict")
        rec = _base_record(episode)
        rec.update(out)
        rec["episode_id"], rec["scene_id"] = episode.episode_id, episode.scene_id
        rec.setdefault("episode_s", time.perf_counter() - t0)
        rec.setdefault("error", None)
        return _clean(rec)
    except Exception as e:
        stop = _stop_in(e)
        if stop is not None:
            # The stop signal's handler ran inside a compiled kernel's call, which wrapped it in
            # a SystemError: the episode was interrupted, it did not fail.
            raise stop from None
        log.warning(
            "episode %s (%s) failed: %s: %s", episode.episode_id, episode.scene_id, type(e).__name__, e
        )
        tb = "".join(traceback.format_exception(e)[-6:])
        return _clean(_error_record(episode, f"{type(e).__name__}: {e}", tb))


_WORKER_FN: RunEpisode | None = None


PR_SET_PDEATHSIG = 1
"""``prctl`` option: the signal the kernel sends a process when its parent dies (Linux)."""


def _die_with_parent(parent_pid: int) -> None:
    """Make this worker process die when ``parent_pid`` does (even on SIGKILL of the parent)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole group; the parent decides
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):
            log.debug("prctl(PR_SET_PDEATHSIG) unavailable; relying on the parent watcher")
    if os.getppid() != parent_pid:  # the parent died before prctl took effect
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(PARENT_POLL_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="r2f-parent-watch", daemon=True).start()


def _init_worker(run_episode: RunEpisode, parent_pid: int | None = None, threads: int = 1) -> None:
    global _WORKER_FN
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    # tqdm (model-loading progress bars) would create a multiprocessing lock in the worker; a
    # killed worker never releases it, and the resource tracker then warns about a leaked
    # semaphore after the parent's "how to resume" line. A thread lock serves a single process.
    tqdm.set_lock(threading.RLock())
    _WORKER_FN = run_episode
    limit_threads(threads)  # workers share the cores: no oversubscribed thread pools


def _worker_run(episode: Episode) -> EpisodeRecord:
    assert _WORKER_FN is not None, "worker not initialised"
    return _run_one(_WORKER_FN, episode)


# --------------------------------------------------------------------------- jsonl


_NUMBER = (int, float)
_JSON_NAMES = {str: "string", bool: "true or false", int: "integer", dict: "object"}
RECORD_TYPES: dict[str, tuple[type, ...]] = {
    "episode_id": (str,),
    "scene_id": (str,),
    "object_category": (str,),
    "success": (bool,),
    "stopped": (bool,),
    "steps": (int,),
    "spl": _NUMBER,
    "path_length": _NUMBER,
    "optimal_path_length": _NUMBER,
    "distance_to_goal": _NUMBER,
    "episode_s": _NUMBER,
    "stop_reason": (str,),
    "outcome": (str,),
    "error": (str,),
    "step_ms": (dict,),
}
"""The JSON types of the record fields that summaries and reports compute with (``None`` is
allowed for every one: a field without a value)."""


def record_type_problem(rec: EpisodeRecord) -> str | None:
    """What is wrong with the types of ``rec``'s fields (:data:`RECORD_TYPES`), or None."""
    for key, types in RECORD_TYPES.items():
        v = rec.get(key)
        if v is None:
            continue
        wrong = not isinstance(v, types) or (isinstance(v, bool) and bool not in types)
        if wrong:
            want = "a number" if types == _NUMBER else f"a JSON {_JSON_NAMES[types[0]]}"
            got = json.dumps(v)[:40]
            return f"field {key!r} of episode {rec.get('episode_id')!r} is {got}, expected {want}"
        if isinstance(v, float) and not math.isfinite(v):
            return f"field {key!r} of episode {rec.get('episode_id')!r} is {v}, expected a finite number"
        if key == "steps" and v < 0:
            return f"field 'steps' of episode {rec.get('episode_id')!r} is {v}, expected >= 0"
    return None


def read_records(path: str | os.PathLike[str], repair: bool = True) -> list[EpisodeRecord]:
    """Records of an ``episodes.jsonl``; a truncated last line is dropped.

    With ``repair``, the file is cut back to its last complete line (and a
    missing final newline is added) so that appending continues cleanly.
    Duplicate keys keep the first record.

    Raises:
        ValueError: for an unparsable line other than the last, naming file and line.
    """
    p = Path(path)
    if not p.exists():
        return []
    data = p.read_bytes()
    records: list[EpisodeRecord] = []
    seen: set[tuple[str, str]] = set()
    good_end = 0
    lines = data.split(b"\n")
    pos = 0
    for lineno, raw in enumerate(lines, start=1):
        end = pos + len(raw)
        last = lineno == len(lines)
        pos = end + 1
        if not raw.strip():
            if not last:
                good_end = pos
            continue
        try:
            rec = json.loads(raw)
            if not isinstance(rec, dict) or "episode_id" not in rec or "scene_id" not in rec:
                raise ValueError("not an episode record")
        except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as e:
            if last:
                log.warning("%s:%d: dropping truncated last line (%s)", p, lineno, e)
                break
            raise ValueError(f"{p}:{lineno}: corrupt record: {e}") from e
        problem = record_type_problem(rec)
        if problem is not None:
            raise ValueError(
                f"{p}:{lineno}: {problem}; the file was edited or damaged: restore it, or start a "
                "fresh --out folder"
            )
        key = record_key(rec["scene_id"], rec["episode_id"])
        if key in seen:
            log.warning("%s:%d: duplicate record for episode %s, keeping the first", p, lineno, key)
        else:
            seen.add(key)
            records.append(rec)
        good_end = min(pos, len(data))
    needs_newline = good_end > 0 and data[good_end - 1 : good_end] != b"\n"
    if repair and (good_end != len(data) or needs_newline):
        with open(p, "r+b") as f:
            f.truncate(good_end)
            if needs_newline:
                f.seek(good_end)
                f.write(b"\n")
            f.flush()
            os.fsync(f.fileno())
    return records


def _append(f: Any, rec: EpisodeRecord) -> None:
    f.write(json.dumps(rec, allow_nan=False) + "\n")
    f.flush()
    os.fsync(f.fileno())


def _flat_diff(old: Any, new: Any, prefix: str = "") -> list[str]:
    """``key: old != new`` for every leaf that differs (nested dicts flattened with dots)."""
    if isinstance(old, dict) and isinstance(new, dict):
        out: list[str] = []
        for k in sorted(set(old) | set(new), key=str):
            out += _flat_diff(old.get(k), new.get(k), f"{prefix}{k}.")
        return out
    if old != new:

        def short(v: Any) -> str:
            r = repr(v)
            return r if len(r) <= 60 else r[:57] + "..."

        return [f"{prefix[:-1]}: recorded {short(old)}, now {short(new)}"]
    return []


def _fresh_run_hint(out: Path) -> str:
    return f"start a fresh run with another --out folder (or delete {out})"


def _check_run_meta(out: Path, meta: dict[str, Any], has_records: bool) -> None:
    """Refuse a folder whose ``run.json`` differs from ``meta``; write ``run.json`` for a new run."""
    path = out / RUN_FILE
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ResumeMismatchError(
                f"{path} is unreadable ({e}), so the records in {out} cannot be matched to this run; "
                + _fresh_run_hint(out)
            ) from None
        if not isinstance(old, dict):
            raise ResumeMismatchError(f"{path} is not a JSON object; " + _fresh_run_hint(out))
        diff = _flat_diff(old, _clean(meta))
        if diff:
            shown = "; ".join(diff[:6]) + (f"; and {len(diff) - 6} more" if len(diff) > 6 else "")
            raise ResumeMismatchError(
                f"{out} holds results of another run ({shown}); " + _fresh_run_hint(out)
            )
        return
    if has_records:
        raise ResumeMismatchError(
            f"{out} holds episode records but no {RUN_FILE}, so they cannot be matched to this run; "
            + _fresh_run_hint(out)
        )
    _write_json_atomic(path, meta)


def _write_json_atomic(path: Path, data: Any) -> None:
    atomic_write(path, json.dumps(_clean(data), indent=2, allow_nan=False) + "\n")


# --------------------------------------------------------------------------- pool


def _pool(workers: int, run_episode: RunEpisode) -> cf.ProcessPoolExecutor:
    return cf.ProcessPoolExecutor(
        max_workers=workers,
        mp_context=mp.get_context("spawn"),
        initializer=_init_worker,
        initargs=(run_episode, os.getpid(), threads_per_worker(workers)),
    )


def _shutdown(pool: cf.ProcessPoolExecutor, kill: bool) -> None:
    """Shut a pool down; with ``kill``, SIGKILL its workers first (interruption: do not wait
    for the in-flight episodes)."""
    if kill:
        procs = list((getattr(pool, "_processes", None) or {}).values())
        for p in procs:
            p.kill()
        for p in procs:
            p.join(timeout=1.0)
        # With its workers dead the pool's manager thread ends at once; waiting for it lets the
        # queues release their semaphores (no "leaked semaphore" warning at exit).
        pool.shutdown(wait=True, cancel_futures=True)
    else:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_pool(
    todo: list[Episode],
    run_episode: RunEpisode,
    workers: int,
    emit: Callable[[EpisodeRecord], None],
) -> None:
    """Run ``todo`` on a spawn process pool, emitting each record as it finishes.

    Each worker holds at most one episode. A worker process that dies breaks
    the pool and takes the in-flight episodes with it; those suspects are then
    rerun one at a time in a fresh single-worker pool: one that kills its
    worker again is recorded as a ``WorkerCrash`` error, the others finish
    normally. Then the pool restarts for the rest.
    """
    queue: deque[Episode] = deque(todo)
    crashes = CrashesInARow("their worker process", "run with workers=1 to see its error")
    while queue:
        suspects: list[Episode] = []
        broken = False
        pool = _pool(workers, run_episode)
        in_flight: dict[cf.Future[EpisodeRecord], Episode] = {}
        try:
            while queue or in_flight:
                while queue and len(in_flight) < workers and not broken:
                    ep = queue.popleft()
                    try:
                        in_flight[pool.submit(_worker_run, ep)] = ep
                    except BrokenProcessPool:
                        queue.appendleft(ep)
                        broken = True
                if not in_flight:
                    break
                done, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    ep = in_flight.pop(fut)
                    try:
                        emit(fut.result())
                    except BrokenProcessPool:
                        suspects.append(ep)
                        broken = True
                if broken and not in_flight:
                    break
        except BaseException:
            _shutdown(pool, kill=True)
            raise
        _shutdown(pool, kill=False)
        if suspects:
            log.warning("a worker process died; rerunning %d episode(s) one by one", len(suspects))
        for ep in suspects:
            alone = _pool(1, run_episode)
            rec: EpisodeRecord | None = None
            try:
                rec = alone.submit(_worker_run, ep).result()
            except BrokenProcessPool:
                rec = None
            except BaseException:
                _shutdown(alone, kill=True)
                raise
            _shutdown(alone, kill=False)
            if rec is not None:
                emit(rec)
                crashes.finished()
                continue
            log.error("episode %s (%s) kills its worker process", ep.episode_id, ep.scene_id)
            emit(_clean(_error_record(ep, "WorkerCrash: the worker process died on this episode")))
            crashes.crashed()


# --------------------------------------------------------------------------- public


class StopRequest:
    """The pending SIGINT / SIGTERM of the running evaluation.

    By default the handler raises :class:`_Stop` at once. A backend whose waits run in
    native code that must not be interrupted by a Python exception (Ray's) sets
    ``defer``; the handler then only records ``signum`` and the backend polls
    :meth:`raise_if_requested`.
    """

    defer = False
    signum: int | None = None

    @classmethod
    def raise_if_requested(cls) -> None:
        if cls.signum is not None:
            raise _Stop(cls.signum)


def _install_stop_handlers() -> dict[int, Any]:
    """SIGINT / SIGTERM raise :class:`_Stop` in the main thread (once); returns the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    fired = False
    StopRequest.signum = None

    def handler(signum: int, frame: Any) -> None:
        nonlocal fired
        if fired:  # a second signal during the clean-up: let the clean-up finish
            return
        fired = True
        if StopRequest.defer:
            StopRequest.signum = signum
            return
        raise _Stop(signum)

    old: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)
    return old


def _restore_handlers(old: Mapping[int, Any]) -> None:
    for sig, h in old.items():
        signal.signal(sig, h)


def run_evaluation(
    episodes: Sequence[Episode],
    run_episode: RunEpisode,
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    task: str = "objectnav",
    policy: str = "",
    encoder: str = "",
    progress: bool = True,
    show_table: bool = True,
    extra_summary: Mapping[str, Any] | None = None,
    run_info: Mapping[str, Any] | None = None,
    retry_errors: bool = False,
    backend: str = "local",
    ray_address: str | None = None,
    locked: bool = False,
) -> dict[str, Any]:
    """Run every episode not yet in ``out_dir/episodes.jsonl``; write and return the summary.

    Args:
        episodes: episodes to evaluate (unique ``(scene_id, episode_id)``).
        run_episode: ``Episode -> record dict`` (see :mod:`r2f.eval.report`
            for the record fields); must be picklable when ``workers > 1`` or
            with the Ray backend.
        out_dir: output folder (created).
        workers: local backend: 1 runs in this process, more uses a ``spawn``
            process pool. Ray backend: the number of actors (default: one per
            cluster CPU when ``workers`` is 1).
        task, policy, encoder: recorded in ``run.json`` and the summary.
        progress: show progress (a bar on a terminal, else a log line every 10 % or 30 s).
        show_table: print the per-category table at the end.
        extra_summary: extra keys for ``summary.json``.
        run_info: more settings that define the run (for the CLI
            :func:`r2f.eval.identity.run_identity`): stored in ``run.json`` with
            task, policy, encoder and the code version; a rerun with other values
            is refused.
        retry_errors: rerun the episodes recorded with an ``error`` (their old
            records are removed from ``episodes.jsonl`` first, atomically).
        backend: ``"local"`` (this process or a process pool) or ``"ray"``
            (:mod:`r2f.eval.ray_backend`; this process still writes every record).
        ray_address: Ray cluster to join (``None``: start a local one).
        locked: the caller holds ``out_dir``'s :class:`RunLock` (it wrote files there first).

    Returns:
        The summary dict (also written to ``out_dir/summary.json``).

    Raises:
        ValueError: for no or duplicate episodes, ``workers < 1`` or an unknown backend.
        ResumeMismatchError: when ``out_dir`` holds another run's results.
        r2f.eval.lock.RunLockedError: when another live run writes ``out_dir``.
        EvaluationInterrupted: on SIGINT / SIGTERM, after writing the summary
            of the finished episodes.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend not in BACKENDS:
        raise ValueError(f"unknown backend {backend!r}; choose one of {', '.join(BACKENDS)}")
    if not episodes:
        raise ValueError("no episodes to evaluate")
    keys = [record_key(e.scene_id, e.episode_id) for e in episodes]
    if len(set(keys)) != len(keys):
        dup = next(k for k in keys if keys.count(k) > 1)
        raise ValueError(f"duplicate episode {dup[1]!r} in scene {dup[0]!r}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {out} is a file")
    out.mkdir(parents=True, exist_ok=True)
    with contextlib.nullcontext() if locked else RunLock(out):
        return _run_locked(
            episodes, keys, run_episode, out, workers=workers, task=task, policy=policy, encoder=encoder,
            progress=progress, show_table=show_table, extra_summary=extra_summary, run_info=run_info,
            retry_errors=retry_errors, backend=backend, ray_address=ray_address,
        )  # fmt: skip


def _run_locked(
    episodes: Sequence[Episode],
    keys: list[tuple[str, str]],
    run_episode: RunEpisode,
    out: Path,
    *,
    workers: int,
    task: str,
    policy: str,
    encoder: str,
    progress: bool,
    show_table: bool,
    extra_summary: Mapping[str, Any] | None,
    run_info: Mapping[str, Any] | None,
    retry_errors: bool,
    backend: str,
    ray_address: str | None,
) -> dict[str, Any]:
    jsonl = out / EPISODES_FILE
    existing = read_records(jsonl)
    meta: dict[str, Any] = {
        "format": RUN_FORMAT,
        "task": task,
        "policy": policy,
        "encoder": encoder,
        "code_version": code_version(),
    }
    meta.update(_clean(dict(run_info or {})))
    _check_run_meta(out, meta, has_records=bool(existing))
    fingerprints = {k: episode_fingerprint(e) for e, k in zip(episodes, keys, strict=True)}
    for r in existing:
        k = record_key(r["scene_id"], r["episode_id"])
        if k in fingerprints and r.get("episode_sha256") != fingerprints[k]:
            raise ResumeMismatchError(
                f"episode {k[1]!r} of scene {k[0]!r} differs from the one recorded in {jsonl} (episode "
                f"content hash {str(r.get('episode_sha256'))[:12]} recorded, {fingerprints[k][:12]} now); "
                + _fresh_run_hint(out)
            )
    if retry_errors and any(r.get("error") for r in existing):
        kept = [r for r in existing if not r.get("error")]
        log.info("retrying %d errored episodes", len(existing) - len(kept))
        atomic_write(jsonl, "".join(json.dumps(r, allow_nan=False) + "\n" for r in kept))
        existing = kept
    done: dict[tuple[str, str], EpisodeRecord] = {}
    for r in existing:
        k = record_key(r["scene_id"], r["episode_id"])
        if k in fingerprints:
            done[k] = r
    todo = [e for e, k in zip(episodes, keys, strict=True) if k not in done]
    if done:
        log.info("resuming: %d of %d episodes already done in %s", len(done), len(episodes), jsonl)
    bar = Progress(len(episodes), f"{task}/{policy}", "episodes", initial=len(done), enabled=progress)
    n_success = sum(1 for r in done.values() if r.get("success") and not r.get("error"))

    def summary_now(complete: bool) -> dict[str, Any]:
        records = [done[k] for k in keys if k in done]
        summary = summarize(records, task=task, policy=policy, encoder=encoder, extra=extra_summary)
        summary["complete"] = complete and len(records) == len(episodes)
        return summary

    old_handlers = _install_stop_handlers()
    stopped_by: str | None = None
    try:
        with open(jsonl, "a", encoding="utf-8") as f:

            def emit(rec: EpisodeRecord) -> None:
                nonlocal n_success
                k = record_key(rec["scene_id"], rec["episode_id"])
                if k in done:  # never write an episode twice
                    return
                rec["episode_sha256"] = fingerprints[k]
                # A stop signal between the append and the bookkeeping would leave a record on
                # disk that the summary does not count: defer it to the end of this block.
                deferring = StopRequest.defer
                StopRequest.defer = True
                try:
                    _append(f, rec)
                    done[k] = rec
                    n_success += bool(rec.get("success")) and not rec.get("error")
                finally:
                    StopRequest.defer = deferring
                if not deferring:
                    StopRequest.raise_if_requested()
                bar.update(1, SR=f"{n_success / len(done):.2f}")

            try:
                if backend == "ray":
                    from r2f.eval.ray_backend import run_on_ray

                    run_on_ray(todo, run_episode, emit, address=ray_address,
                               actors=None if workers == 1 else workers)  # fmt: skip
                elif workers == 1 or len(todo) <= 1:
                    for ep in todo:
                        emit(_run_one(run_episode, ep))
                else:
                    _run_pool(todo, run_episode, workers, emit)
            except _Stop as e:
                stopped_by = signal.Signals(e.signum).name
            except KeyboardInterrupt:
                stopped_by = "KeyboardInterrupt"
            finally:
                bar.close()
        if stopped_by is not None:
            summary = summary_now(complete=False)
            summary["interrupted"] = stopped_by
            _write_json_atomic(out / SUMMARY_FILE, summary)
            raise EvaluationInterrupted(stopped_by, len(done), len(episodes), summary)
    finally:
        _restore_handlers(old_handlers)
    summary = summary_now(complete=True)
    _write_json_atomic(out / SUMMARY_FILE, summary)
    if show_table:
        print_table(summary)
    return summary
