"""Named random streams derived from a scenario's seed.

Each consumer (the history noise, the drone's initial state, GPS noise, process noise, ...) draws from
its own stream, so adding a draw in one place never shifts the numbers of another, and the in-process
closed loop and the SITL processes see the very same draws for the same seed.
"""

from __future__ import annotations

import zlib

import numpy as np


def stream(seed: int, name: str) -> np.random.Generator:
    """The generator for stream ``name`` of run ``seed`` (stable across runs and platforms)."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]))
