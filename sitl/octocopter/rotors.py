"""First-order motor dynamics: τ_m ω̇ = ω_cmd − ω, with ω_cmd clipped to [ω_min, ω_max].

Solved exactly over a step with the command held (a zero-order hold), so the rotor speed at any
fraction θ of the step is ω_cmd + (ω₀ − ω_cmd) e^{−θh/τ_m}; the rigid-body RK4 reads it at its stage
times instead of freezing the thrust for the whole step.
"""

from __future__ import annotations

import math

import numpy as np
from numba.extending import register_jitable as jitable


def decay(h: float, tau: float) -> tuple[float, float, float]:
    """e^{−θh/τ} for θ = 0, ½, 1."""
    return (1.0, math.exp(-0.5 * h / tau), math.exp(-h / tau))


def speeds_at(w0, wc, e):
    """Rotor speeds at a stage with decay factor e."""
    out = np.empty(len(w0))
    speeds_into(np.asarray(w0, dtype=float), np.asarray(wc, dtype=float), e, out)
    return out.tolist()


def command(omega_sq, omega_min, omega_max):
    """Wanted ω² (from the allocator) → clipped speed commands."""
    out = np.empty(len(omega_sq))
    command_into(np.asarray(omega_sq, dtype=float), omega_min, omega_max, out)
    return out.tolist()


@jitable
def speeds_into(w0, wc, e, out):
    for i in range(w0.size):
        out[i] = wc[i] + (w0[i] - wc[i]) * e


@jitable
def command_into(omega_sq, omega_min, omega_max, out):
    lo, hi = omega_min * omega_min, omega_max * omega_max
    for i in range(omega_sq.size):
        w = omega_sq[i]
        out[i] = omega_min if w <= lo else omega_max if w >= hi else math.sqrt(w)
