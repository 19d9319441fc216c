"""Independent tasks in parallel: in this process, in worker processes on this machine, or on a
Dask cluster.

:func:`map_ordered` is the one way ribbonplan runs many independent jobs (the starts of
``plan --starts K``, the sweeps of ``benchmarks/``): ``function(item)`` for every item, the
results in the items' order whatever order they finish in, so that a result never depends on
how many workers computed it. With ``scheduler`` (the address of a running
``dask.distributed`` scheduler, e.g. ``tcp://10.0.0.5:8786``) the tasks go to that cluster;
this needs the optional extra ``ribbonplan[dask]``. ``function`` and the items must be
picklable (a module-level function and plain data).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any, TypeVar

from ribbonplan.errors import InputError

Item = TypeVar("Item")
Result = TypeVar("Result")

#: Seconds to wait for a Dask scheduler to answer.
SCHEDULER_TIMEOUT = 20.0


def available_cores() -> int:
    """The CPU cores this process may run on (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int | None) -> int:
    """The worker processes to run: ``workers``, or :func:`available_cores` for ``None``.

    Raises:
        InputError: naming ``workers`` for a count below 1 or above the cores this process
            may run on (more processes than cores only add their memory).
    """
    cores = available_cores()
    if workers is None:
        return cores
    if workers < 1:
        raise InputError("workers", f"must be at least 1, got {workers}")
    if workers > cores:
        raise InputError(
            "workers", f"must be at most the {cores} cores this process may run on, got {workers}"
        )
    return workers


def map_ordered(
    function: Callable[[Item], Result],
    items: Iterable[Item],
    workers: int | None = None,
    scheduler: str | None = None,
    on_result: Callable[[int, Result], Any] | None = None,
) -> list[Result]:
    """``[function(item) for item in items]``, computed in parallel.

    Args:
        function: a picklable function of one item.
        items: the tasks' inputs.
        workers: processes on this machine, at most :func:`available_cores` (the default);
            1 runs every task in this process, as does a daemonic process (a worker of a
            :class:`multiprocessing.Pool`, which may start no processes of its own). Ignored
            with ``scheduler``.
        scheduler: address of a Dask scheduler to send the tasks to instead.
        on_result: called as ``on_result(index, result)`` as each task finishes (in the
            order they finish).

    Raises:
        InputError: naming ``workers`` for a count below 1 or above the cores
            (:func:`check_workers`), or ``scheduler`` when Dask is not installed or the
            scheduler cannot be reached.
    """
    items = list(items)
    done = on_result or (lambda _index, _result: None)
    if scheduler is not None:
        return _map_on_dask(function, items, scheduler, done)
    workers = check_workers(workers)
    if workers == 1 or len(items) <= 1 or multiprocessing.current_process().daemon:
        results = []
        for index, item in enumerate(items):
            results.append(function(item))
            done(index, results[-1])
        return results
    found: dict[int, Result] = {}
    with ProcessPoolExecutor(max_workers=min(workers, len(items))) as pool:
        futures = {pool.submit(function, item): index for index, item in enumerate(items)}
        for future in as_completed(futures):
            found[futures[future]] = future.result()
            done(futures[future], found[futures[future]])
    return [found[index] for index in range(len(items))]


def _map_on_dask(
    function: Callable[[Item], Result],
    items: list[Item],
    scheduler: str,
    done: Callable[[int, Result], Any],
) -> list[Result]:
    try:
        from dask.distributed import Client
        from dask.distributed import as_completed as dask_completed
    except ImportError:
        raise InputError("scheduler", "needs Dask: pip install 'ribbonplan[dask]'") from None
    try:
        client = Client(scheduler, timeout=SCHEDULER_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as error:
        raise InputError("scheduler", f"cannot reach {scheduler!r}: {error}") from None
    with client:
        futures = client.map(function, items, pure=False)
        index = {future.key: i for i, future in enumerate(futures)}
        found = {}
        for future in dask_completed(futures):
            i = index[future.key]
            found[i] = future.result()
            done(i, found[i])
        return [found[i] for i in range(len(items))]
