"""One BLAS thread per process.

numpy and scipy each bundle an OpenBLAS, which starts a thread per core at its first large enough
call and lets those threads spin-wait afterwards. A single seed of a campaign then held two cores,
and a pool of two workers on a 2-core machine ran no faster than one (docs/performance.md). Roost's parallelism is across processes (the campaign engine's
workers, the processes of ``roost up``), each of which runs one seed or one vehicle at a time, so each
holds the libraries' thread pools to one thread (threadpoolctl), once their modules are loaded:
the process shells and the campaign engine call :func:`one_thread` after their imports, before any
work. The per-seed records of the closed loop are the same to the bit either way.
"""

from __future__ import annotations

import functools


@functools.cache
def one_thread() -> None:
    """Limit every BLAS/OpenMP pool loaded in this process to one thread (once per process; a forked
    child inherits the limit with the libraries)."""
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
