"""Kernels compiled by numba at their first call, not at import.

The per-physics-step arithmetic (the point mass, the judge's scan, the pads of the aircraft models)
runs as numba-compiled loops. Importing numba and its first dispatch cost a process a large part of
its start-up (docs/performance.md), which the processes that never call a kernel (the aircraft
simulator, the ground station) should not pay: :func:`kernel` defers both to the first call. The compiled code is cached on disk (``cache=True``:
in ``__pycache__`` beside the kernel's module, or numba's user-wide cache when that is read-only), so
only the first process after a change compiles.

Modules whose every user needs their kernels at once (the guidance service's filter and planner,
the octocopter's loop) use ``numba.njit(cache=True)`` directly, with ``register_jitable`` helpers.

A kernel here must be self-contained (plain loops and ``math`` over arrays and scalars, no call to
another kernel): numba compiles what its globals name, and a kernel's name is this wrapper.
``kernel(fn).py_func`` is the plain function, for tests that run the same source uncompiled.
"""

from __future__ import annotations

import functools


def kernel(fn):
    compiled = None

    @functools.wraps(fn)
    def call(*args):
        nonlocal compiled
        if compiled is None:
            import numba
            compiled = numba.njit(cache=True)(fn)
        return compiled(*args)

    call.py_func = fn
    return call
