"""Ray backend of :func:`r2f.eval.runner.run_evaluation`: episodes fanned out over a Ray cluster.

One actor per cluster CPU (or ``actors``) receives the picklable ``run_episode``
once, so that a :class:`~r2f.eval.runner.PerProcess` factory builds its simulator,
encoder and agent once per actor. Each actor holds at most one episode at a time;
records come back to the driver, which alone appends them to ``episodes.jsonl``
(through ``emit``): resume, dedup and crash safety are those of the local pool.
Before the first episode every actor reports its code version; one that differs
from the driver's aborts the run.

An actor that dies (its process crashed or its node was lost) costs only its
in-flight episode: that episode is recorded as a ``WorkerCrash`` error and a
fresh actor takes its place; after
:data:`~r2f.eval.runner.MAX_CRASHES_IN_A_ROW` crashes in a row the run aborts.

``address=None`` starts a local Ray instance (``num_cpus`` defaults to this
machine's CPUs) and shuts it down at the end; an address (``auto``,
``ray://host:10001`` or ``host:6379``) joins an existing cluster and leaves it
running (see ``docs/SCALING.md``).
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from r2f.types import Episode

log = logging.getLogger(__name__)

__all__ = ["RayBackendConfig", "run_on_ray"]


@dataclass
class RayBackendConfig:
    """Settings of the Ray backend."""

    cpus_per_actor: float = 1.0
    """CPUs Ray reserves for each actor (one episode runs on one core)."""
    local_num_cpus: int | None = None
    """CPUs of a locally started Ray instance (``None``: all of this machine's)."""
    poll_s: float = 0.2
    """The driver wakes at least this often (s) to notice SIGINT / SIGTERM."""
    local_object_store_bytes: int = 256 * 1024**2
    """Object store of a locally started Ray instance. Only episodes and records (kilobytes) and
    the pickled runner travel through it; Ray's default (30 % of RAM) would reserve gigabytes."""


def _actor_class(ray: Any) -> Any:
    """The episode actor (defined lazily: importing this module must not need Ray)."""

    class EpisodeActor:
        def __init__(self, run_episode: Callable[[Episode], Any]) -> None:
            self.run_episode = run_episode

        def code_version(self) -> dict[str, str]:
            from r2f.eval.identity import code_version

            return code_version()

        def run(self, episode: Episode) -> dict[str, Any]:
            from r2f.eval.runner import _run_one

            return _run_one(self.run_episode, episode)

    return ray.remote(EpisodeActor)


def _check_same_code(ray: Any, actors: list[Any]) -> None:
    """Every actor runs the driver's code (a node with other code would write other records
    under the driver's ``run.json``)."""
    from r2f.eval.identity import code_version

    mine = code_version()
    for version in ray.get([a.code_version.remote() for a in actors]):
        if version != mine:
            raise RuntimeError(
                f"a Ray node runs other r2f code ({version}) than this driver ({mine}); install the "
                "same commit on every node"
            )


def run_on_ray(
    todo: Sequence[Episode],
    run_episode: Callable[[Episode], Any],
    emit: Callable[[dict[str, Any]], None],
    *,
    address: str | None = None,
    actors: int | None = None,
    config: RayBackendConfig | None = None,
) -> None:
    """Run ``todo`` on Ray actors, calling ``emit`` in this process with each record as it finishes.

    Raises:
        RuntimeError: when Ray is missing or cannot start / connect, or when
            actors keep dying (see the module docstring).
    """
    from r2f.eval.runner import CrashesInARow, StopRequest, _clean, _error_record, _Stop

    try:
        import ray
        from ray.exceptions import RayActorError
    except ImportError as e:  # pragma: no cover - ray is in requirements.lock
        raise RuntimeError("the Ray backend needs the 'ray' package (see requirements.lock)") from e
    cfg = config or RayBackendConfig()
    check_ray_address(address)  # ray.init has no timeout: an unreachable address would hang it
    started_here = False
    interrupted = False
    if not ray.is_initialized():
        try:
            if address is None:
                ray.init(
                    num_cpus=cfg.local_num_cpus,
                    object_store_memory=cfg.local_object_store_bytes,
                    include_dashboard=False,
                    log_to_driver=False,
                )
            else:
                ray.init(address=address, log_to_driver=False)
        except Exception as e:
            where = "a local Ray instance" if address is None else f"the Ray cluster at {address!r}"
            raise RuntimeError(f"cannot start or reach {where}: {type(e).__name__}: {e}") from e
        started_here = True
    StopRequest.defer = True  # a Python exception must not surface inside Ray's native wait
    try:
        n_cpus = int(ray.cluster_resources().get("CPU", 1))
        n = max(1, min(actors or max(1, int(n_cpus // cfg.cpus_per_actor)), len(todo)))
        actor_cls = _actor_class(ray).options(num_cpus=cfg.cpus_per_actor, max_restarts=0)
        fn_ref = ray.put(run_episode)
        log.info("ray: %d actors on a cluster with %d CPUs", n, n_cpus)
        idle = [actor_cls.remote(fn_ref) for _ in range(n)]
        _check_same_code(ray, idle)
        queue = list(reversed(todo))
        in_flight: dict[Any, tuple[Any, Episode]] = {}
        crashes = CrashesInARow("their Ray actor", "run with --backend local to see its error")
        try:
            while queue or in_flight:
                while queue and idle:
                    actor, ep = idle.pop(), queue.pop()
                    in_flight[actor.run.remote(ep)] = (actor, ep)
                ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=cfg.poll_s)
                StopRequest.raise_if_requested()
                for ref in ready:
                    actor, ep = in_flight.pop(ref)
                    try:
                        rec = ray.get(ref)
                    except RayActorError:
                        log.error("episode %s (%s) killed its Ray actor", ep.episode_id, ep.scene_id)
                        emit(_clean(_error_record(ep, "WorkerCrash: the Ray actor died on this episode")))
                        crashes.crashed()
                        idle.append(actor_cls.remote(fn_ref))
                        continue
                    crashes.finished()
                    emit(rec)
                    idle.append(actor)
        except _Stop:
            interrupted = True
            raise
        finally:
            for actor, _ in in_flight.values():
                ray.kill(actor)
            for actor in idle:
                ray.kill(actor)
    finally:
        StopRequest.defer = False
        # On an interruption the local instance is left to Ray's exit hook, so that the records'
        # summary is written first (a shutdown takes seconds).
        if started_here and not interrupted:
            ray.shutdown()


RAY_CONNECT_TIMEOUT_S = 5.0
"""How long (s) :func:`check_ray_address` waits for a cluster's port to answer."""


def check_ray_address(address: str | None, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """Refuse a Ray address that cannot work, within ``timeout`` seconds: a ``ray://`` address
    without the Ray client installed, a malformed ``HOST:PORT``, or a port that does not answer.
    ``None`` (a local instance) and ``auto`` (the cluster started on this machine) pass.

    Raises:
        UsageError: naming the address and the fix.
    """
    from r2f.eval.validation import UsageError

    if address is None or address == "auto":
        return
    target = address
    if address.startswith("ray://"):
        import importlib.util

        if importlib.util.find_spec("grpc") is None:
            raise UsageError(
                f"--address {address}: ray:// addresses need the Ray client (pip install 'ray[client]'); "
                "or give the cluster's HOST:6379"
            )
        target = address[len("ray://") :]
    host, sep, port_text = target.rpartition(":")
    if not sep or not host or not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise UsageError(f"--address {address}: expected auto, HOST:PORT or ray://HOST:PORT")
    import socket

    try:
        with socket.create_connection((host.strip("[]"), int(port_text)), timeout=timeout):
            pass
    except OSError as e:
        why = "no answer" if isinstance(e, TimeoutError) else (e.strerror or type(e).__name__)
        raise UsageError(
            f"--address {address}: cannot reach a Ray cluster there within {timeout:g} s ({why}); "
            "start one with 'ray start --head' or check the address"
        ) from None
