"""Map a pure function over work items and hand back the results as they complete.

The engine knows nothing of what an item means (a seed, a grid point and a seed, a history draw): the
caller gives a function ``fn(item) -> result`` that depends on its argument alone, so a result is
the same whichever process or host computed it, in whatever order.

- ``scheduler=None``: a local pool of ``workers`` processes (``workers=1``: inline, no pool),
  started by a fork server (:data:`POOL_START`): one host needs no scheduler.
- ``scheduler="tcp://host:8786"``: the tasks go to that Dask cluster (``dask scheduler`` and ``dask
  worker`` processes on any hosts that can import this package). Dask re-runs the task of a worker
  that dies on another worker, so a lost worker costs only its tasks in flight. A connected
  ``distributed.Client`` (from :func:`connect`) may stand for the address: it is then the caller's
  to close, so several maps share one connection.

Items are sent in batches of ``batch`` so that cheap items (a single fit) do not drown in per-task
overhead; results are still yielded one item at a time, as ``(item, result)``. Whatever runs them
holds its BLAS to one thread first (roost.blas): the parallelism is the workers'.
"""

from __future__ import annotations

import multiprocessing
import os
import socket
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from roost import blas
from roost.errors import InputError

CONNECT_TIMEOUT = 3.0   # s to reach a scheduler before giving up
# How the local pool's workers start: chosen, not inherited from the platform's default. Forking the
# caller, which may run threads (Zenoh's, Dask's, a test runner's), can deadlock a worker on a lock a
# thread held, warns from Python 3.12 on, and stops being Linux's default in 3.14. A worker's results
# do not depend on it: each item is computed from its argument alone.
POOL_START = "forkserver"


class SchedulerError(InputError):
    """The scheduler cannot be reached or the address is not one."""


def _run_batch(fn: Callable[[Any], Any], batch: Sequence[Any]) -> list:
    blas.one_thread()
    return [fn(item) for item in batch]


def batches(items: Sequence[Any], size: int) -> list[list[Any]]:
    return [list(items[i:i + size]) for i in range(0, len(items), max(1, size))]


def default_workers() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


def imap_unordered(fn: Callable[[Any], Any], items: Iterable[Any], *, scheduler=None,
                   workers: int | None = None, batch: int = 1,
                   connect_timeout: float = CONNECT_TIMEOUT) -> Iterator[tuple[Any, Any]]:
    """``(item, fn(item))`` for every item, in completion order. ``fn`` must be picklable by reference
    (a module-level function, or a functools.partial of one)."""
    items = list(items)
    if not items:
        return iter(())
    groups = batches(items, batch)
    if scheduler is not None:
        if isinstance(scheduler, str):
            return _dask(connect(scheduler, connect_timeout), fn, groups, close=True)
        return _dask(scheduler, fn, groups, close=False)
    workers = max(1, min(workers or default_workers(), len(groups)))
    if workers == 1:
        blas.one_thread()
        return ((item, fn(item)) for item in items)
    return _pool(fn, groups, workers)


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A Dask client of the scheduler at ``address``; a :class:`SchedulerError` if it is not there."""
    _reachable(address, timeout)
    import asyncio

    from distributed import Client
    from distributed.comm import connect as comm_connect

    async def handshake() -> None:
        comm = await comm_connect(address, timeout=timeout)
        await comm.close()

    try:
        # The handshake first: a Client that fails half-way lingers and stalls the exit for seconds.
        asyncio.run(handshake())
        return Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:   # whatever answers at that address, it is not a scheduler we can use
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise SchedulerError(f"--scheduler {address}: cannot reach a Dask scheduler ({text})") from None


def _reachable(address: str, timeout: float) -> None:
    """Fail fast on a TCP address nothing listens at: Dask itself retries a refused connection until
    its timeout, and importing it takes seconds on a busy machine."""
    scheme, _, rest = address.rpartition("://")
    if scheme not in ("", "tcp"):
        return                          # tls://, ws://...: left to Dask
    host, _, port = rest.rpartition(":")
    if not host or not port.isdigit():
        raise SchedulerError(f"--scheduler {address}: expected tcp://HOST:PORT")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        raise SchedulerError(f"--scheduler {address}: cannot reach a Dask scheduler "
                             f"({exc.strerror or type(exc).__name__})") from None


def _dask(client, fn, groups, close: bool) -> Iterator[tuple[Any, Any]]:
    from distributed import as_completed

    try:
        # pure=False: every batch is its own task even if an identical one ran before on this cluster.
        futures = client.map(_run_batch, [fn] * len(groups), groups, pure=False)
        index = {f.key: g for f, g in zip(futures, groups)}
        for future in as_completed(futures, loop=client.loop):
            group = index.pop(future.key)
            results = future.result()
            future.release()
            yield from zip(group, results)
    finally:
        if close:
            client.close()


def _pool(fn, groups, workers: int) -> Iterator[tuple[Any, Any]]:
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=multiprocessing.get_context(POOL_START))
    try:
        pending = {pool.submit(_run_batch, fn, g): g for g in groups}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                yield from zip(pending.pop(future), future.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
