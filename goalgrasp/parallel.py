"""Many independent tasks, one interface: local processes or a Ray cluster.

    for result in run_tasks(make_scene, items, setup=load_models, setup_args=(weights,),
                            workers=4):               # local processes (fork), as before
        ...
    for result in run_tasks(make_scene, items, setup=load_models, setup_args=(weights,),
                            ray="auto"):              # tasks on the Ray cluster
        ...

``setup(*setup_args)`` runs once in each worker process before its first task (it loads the
models and the body into module state); ``task(item)`` runs once per item and its results
come back in completion order. The commands that make many things (``generate --batch``,
``corpus grasps|motions|make``, ``evaluate``) go through :func:`run_tasks`, so they run the
same code whatever runs them; each task's output depends on its item alone, so the files are
the same bytes on one process, several, or a cluster.

Backends:
    * ``ray=None, workers=1``: in this process, in order (``setup`` runs here);
    * ``ray=None, workers=N``: ``N`` forked processes (``multiprocessing`` pool);
    * ``ray="auto"`` (the cluster ``ray start`` made on this node), ``"local"`` (a one-machine
      cluster started here) or an address (``"HOST:6379"``, ``"ray://HOST:10001"``): Ray
      tasks of one CPU each; a task whose worker dies is rerun (``max_retries``), and
      ``task`` and ``setup`` must be importable on every node (goalgrasp installed there).
      A Ray session this process already opened (``ray.init``) is used as it is.

Ray is an optional extra (``pip install 'goalgrasp[ray]'``): it is imported only here, when a
``ray`` backend is asked for.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import uuid
from collections.abc import Callable, Iterable, Iterator
from typing import Any, TypeVar

__all__ = ["RAY_HINT", "check_backend", "connect_ray", "run_tasks"]

T = TypeVar("T")
R = TypeVar("R")

#: How to get Ray, for the error messages.
RAY_HINT = "install it with pip install 'goalgrasp[ray]' (or pip install 'ray==2.61.0')"


def check_backend(workers: int, ray: str | None) -> None:
    """One-line ValueError for a bad ``workers`` count or ``ray`` address."""
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers!r}")
    if ray is not None and (not isinstance(ray, str) or not ray.strip()):
        raise ValueError(f"--ray must be 'auto', 'local' or a cluster address such as "
                         f"HOST:6379, got {ray!r}")


def connect_ray(address: str) -> Any:
    """Join the Ray cluster at ``address`` (``"auto"``, ``"local"`` or ``HOST:PORT``) unless
    this process is connected already; returns the ``ray`` module.

    Raises:
        ValueError: Ray is not installed, or no cluster answers at ``address`` (one line).
    """
    try:
        import ray
    except ImportError:
        raise ValueError(f"--ray needs Ray, which is not installed; {RAY_HINT}") from None
    if ray.is_initialized():
        return ray
    try:
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except (ConnectionError, RuntimeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"--ray {address}: no Ray cluster answered ({first}); start one with "
                         "`ray start --head`, or pass its address HOST:6379, or 'local'"
                         ) from None
    return ray


def run_tasks(
    task: Callable[[T], R],
    items: Iterable[T],
    *,
    setup: Callable[..., None] | None = None,
    setup_args: tuple = (),
    workers: int = 1,
    ray: str | None = None,
    max_retries: int = 3,
    in_flight: int | None = None,
) -> Iterator[R]:
    """``task(item)`` for every item, yielded in completion order (module doc).

    Args:
        task: a module-level (picklable) function of one item.
        items: the work; each item picklable.
        setup: called as ``setup(*setup_args)`` once in each worker process before its tasks.
        workers: local processes (without ``ray``); 1 runs everything in this process.
        ray: None (local), ``"auto"``, ``"local"`` or a Ray cluster address.
        max_retries: Ray only: reruns of a task whose worker process died.
        in_flight: Ray only: most tasks submitted at once (default: twice the cluster's CPUs,
            at least 8), so millions of items never sit in the scheduler together.
    Raises:
        whatever ``task`` or ``setup`` raises (from a Ray worker: the original exception
        type); ValueError for a bad backend (:func:`check_backend`, :func:`connect_ray`).
    """
    check_backend(workers, ray)
    if ray is not None:
        return _ray_tasks(task, items, setup, setup_args, ray, max_retries, in_flight)
    return _local_tasks(task, items, setup, setup_args, workers)


def _local_tasks(task, items, setup, setup_args, workers) -> Iterator:
    if workers == 1:
        if setup is not None:
            setup(*setup_args)
        yield from map(task, items)
        return
    with mp.get_context("fork").Pool(workers, setup, setup_args) as pool:
        yield from pool.imap_unordered(task, items)


# --- Ray ---------------------------------------------------------------------------------------
_ready: set[str] = set()  # setups done in this (worker) process, by run token


def _ray_call(token: str, setup_pair: tuple, task: Callable, item: Any) -> Any:
    """One Ray task: this worker's setup for the run ``token`` (once), then ``task(item)``."""
    if token not in _ready:
        setup, args = setup_pair
        if setup is not None:
            setup(*args)
        _ready.add(token)
    return task(item)


def _ray_tasks(task, items, setup, setup_args, address, max_retries, in_flight) -> Iterator:
    ray = connect_ray(address)
    if in_flight is None:
        in_flight = max(8, 2 * int(ray.cluster_resources().get("CPU", 1)))
    token = uuid.uuid4().hex
    setup_ref = ray.put((setup, setup_args))
    remote = ray.remote(_ray_call).options(num_cpus=1, max_retries=max_retries,
                                           retry_exceptions=False)
    source = iter(items)
    pending: list = []
    try:
        for item in source:
            pending.append(remote.remote(token, setup_ref, task, item))
            if len(pending) >= in_flight:
                break
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for item in source:  # keep the cluster busy: one new task per finished one
                pending.append(remote.remote(token, setup_ref, task, item))
                break
            try:
                yield ray.get(ready[0])
            except ray.exceptions.RayTaskError as exc:  # the task's own exception
                cause = getattr(exc, "cause", None)
                raise (cause if isinstance(cause, Exception) else exc.as_instanceof_cause()
                       ) from None
    finally:
        for ref in pending:  # the caller stopped early or a task failed: drop the rest
            with contextlib.suppress(Exception):
                ray.cancel(ref)
