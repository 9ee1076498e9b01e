"""Rotor geometry, the allocation matrix and its saturation-aware inverse (docs/problem.md, octocopter Q1).

Body frame FRD (x forward along arm 1, y right, z down). Rotor i sits on the arm at angle α_i from
body x towards body y, at distance l_i, and pushes with T_i = c_T ω_i² along −z_body. Its moment
arm gives τ = r × F = (−l sin α · T, l cos α · T, 0), and its reaction torque is s_i c_Q ω_i² about
z_body, with s_i = ±1 its spin sign. The octocopter problem's default: α_i = (i − 1)·45°, s = (−1, +1, −1, …):

    τx = l (−s45 T2 − T3 − s45 T4 + s45 T6 + T7 + s45 T8)
    τy = l (T1 + s45 T2 − s45 T4 − T5 − s45 T6 + s45 T8)
    τz = −Q1 + Q2 − Q3 + Q4 − Q5 + Q6 − Q7 + Q8

so that (u_T, τx, τy, τz)ᵀ = A ω², A = [c_T ··· c_T; −l c_T sin α_i; l c_T cos α_i; s_i c_Q] (the first
row is c_T for every rotor; the problem's printed matrix is garbled there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba.extending import register_jitable as jitable

from roost.errors import InputError


@dataclass(frozen=True)
class RotorTable:
    angle: np.ndarray  # rad, from body x towards body y
    arm: np.ndarray    # m
    spin: np.ndarray   # ±1: sign of the reaction torque about z_body


def rotor_table(frame: str = "plus", arm_length: float = 0.25, n: int = 8, first_spin: int = -1) -> RotorTable:
    """Evenly spaced arms: ``plus`` has arm 1 on body x; ``x`` turns all arms by half a spacing."""
    if frame not in ("plus", "x"):
        raise InputError(f"frame: must be 'plus' or 'x', got {frame!r}")
    if n < 4 or n % 2:
        raise InputError(f"n: must be an even number >= 4, got {n}")
    offset = 0.0 if frame == "plus" else math.pi / n
    i = np.arange(n)
    return RotorTable(angle=offset + 2 * math.pi * i / n, arm=np.full(n, float(arm_length)),
                      spin=first_spin * (-1.0) ** i)


def positions(table: RotorTable) -> np.ndarray:
    """Rotor hubs in the body frame, shape (n, 3) (z = 0: the rotor plane holds the centre of mass)."""
    return np.stack([table.arm * np.cos(table.angle), table.arm * np.sin(table.angle), np.zeros_like(table.arm)], 1)


def matrix(table: RotorTable, c_T: float, c_Q: float) -> np.ndarray:
    """A, 4 × n: (u_T, τx, τy, τz) = A ω²."""
    return np.vstack([np.full(table.angle.size, c_T),
                      -c_T * table.arm * np.sin(table.angle),
                      c_T * table.arm * np.cos(table.angle),
                      c_Q * table.spin])


@dataclass(frozen=True)
class Allocator:
    """ω² from a wanted (u_T, τx, τy, τz), within [ω_min², ω_max²], priorities thrust > roll/pitch > yaw.

    The minimum-norm solution A⁺w is linear in w, so it splits into a thrust part, a roll/pitch part
    and a yaw part. Thrust is clipped to what uniform rotor speeds can give; then the largest fraction
    of the roll/pitch part, and after it of the yaw part, that keeps every rotor within its limits is
    found in closed form (each rotor bounds the fraction by a linear inequality). When nothing
    saturates this is exactly A⁺w. It does not search the 4-dimensional null space for more authority.
    """

    A: np.ndarray
    pinv: np.ndarray
    lo: float   # ω_min²
    hi: float   # ω_max²

    @classmethod
    def build(cls, table: RotorTable, c_T: float, c_Q: float, omega_min: float, omega_max: float) -> "Allocator":
        A = matrix(table, c_T, c_Q)
        return cls(A=A, pinv=np.linalg.pinv(A), lo=omega_min ** 2, hi=omega_max ** 2)

    def columns(self) -> np.ndarray:
        """The pseudo-inverse's columns (thrust, τx, τy, τz) as the rows of a contiguous 4 × n array."""
        return np.ascontiguousarray(self.pinv.T)

    def speeds_squared(self, wrench) -> np.ndarray:
        out = np.empty(self.pinv.shape[0])
        allocate(self.columns(), self.lo, self.hi, *(float(w) for w in wrench), out)
        return out


@jitable
def _largest_fraction(base, part, lo, hi):
    """Largest s in [0, 1] with lo ≤ base_i + s·part_i ≤ hi for every i (base is within bounds)."""
    s = 1.0
    for i in range(base.size):
        b, p = base[i], part[i]
        if p > 0.0 and b + p > hi:
            s = min(s, (hi - b) / p)
        elif p < 0.0 and b + p < lo:
            s = min(s, (lo - b) / p)
    return max(s, 0.0)


@jitable
def allocate(cols, lo, hi, thrust, tx, ty, tz, out):
    """ω² into ``out`` (n); ``cols`` from :meth:`Allocator.columns`. The core of
    :meth:`Allocator.speeds_squared`, compiled into the onboard loop."""
    n = cols.shape[1]
    for i in range(n):
        out[i] = thrust * cols[0, i] + tx * cols[1, i] + ty * cols[2, i] + tz * cols[3, i]
    if lo <= out.min() and out.max() <= hi:  # nothing saturates: A⁺w exactly
        return
    # Uniform speeds give thrust k·ct_i; clip it so the base point itself is feasible.
    t_lo, t_hi = -math.inf, math.inf
    for i in range(n):
        c = cols[0, i]
        if c > 0.0:
            t_lo, t_hi = max(t_lo, lo / c), min(t_hi, hi / c)
    thrust = min(max(thrust, t_lo), t_hi)
    base = np.empty(n)
    part = np.empty(n)
    for i in range(n):
        base[i] = thrust * cols[0, i]
        part[i] = tx * cols[1, i] + ty * cols[2, i]
    s = _largest_fraction(base, part, lo, hi)
    for i in range(n):
        base[i] = base[i] + s * part[i]
        part[i] = tz * cols[3, i]
    s = _largest_fraction(base, part, lo, hi)
    for i in range(n):
        # Round-off can put a value an ulp outside.
        out[i] = min(max(base[i] + s * part[i], lo), hi)
