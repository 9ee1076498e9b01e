"""The loiter models, side by side: one small interface over roost.circle, roost.drift, roost.orbit,
and the scheduled circle (below).

Each model maps its parameters q (at t = 0) and times t to the channels

    [x, y, z, ψ, v_x, v_y, v_z, a]      (mission frame; ψ the yaw, unwrapped; v the ground velocity)

and their derivatives by q. ``a`` is the model's own phase angle (the yaw for the circle and the
drift, the course for the orbit): with the position it is the state of the flow, so that the state
at another time is again a parameter vector (:meth:`LoiterModel.shift`) — the estimator fits at a
reference time inside the history and maps back exactly.

The scheduled circle (``schedule``) is the path of an autopilot that holds the circle model's position
against time in a steady wind w (docs/jsbsim.md, "A scheduled loiter"): the circle's positions and
ground velocity, course φ = ψ0 + (v/ρ) t, but a yaw crabbed into the wind, along the air velocity
v e_φ − w: ψ = φ + atan2(−w_⊥, v − w_∥) (w_∥, w_⊥ the wind along e_φ and to its right). q = (x0, y0,
z0, ψ0, v, ρ, w_x, w_y), ψ0 the course at t = 0; with w = 0 it is the circle. Not among the automatic
choice's candidates (``NAMES``): it is a procedure the operator chooses, and says so
(``guidance.estimator: schedule``).

The broadcast measures [x, y, z, ψ] and, when its velocity is noisy rather than absent, [v_x, v_y,
v_z] (``MEASURED`` and ``MEASURED_WITH_VELOCITY`` below). The guidance needs position, velocity and
acceleration (:meth:`LoiterModel.kinematics`); the prediction-error covariance needs ∂r/∂q.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from roost import circle, drift, jit, orbit

CHANNELS = ("x", "y", "z", "psi", "vx", "vy", "vz")
MEASURED = (0, 1, 2, 3)
MEASURED_WITH_VELOCITY = (0, 1, 2, 3, 4, 5, 6)
STATE_ROWS = [0, 1, 2, 7]       # position and phase angle: the first four parameters of every model
NAMES = ("circle", "drift", "orbit")


def _circle_evaluate(q, t, jacobian: bool = True):
    """The circle in the common channel layout: the broadcast rows of roost.circle, plus velocity."""
    _, _, _, _, v, rho = (float(a) for a in q)
    t = np.atleast_1d(np.asarray(t, float))
    n = t.size
    H = np.empty((n, 8))
    H[:, :4] = circle.measure(q, t)
    phi = H[:, 3]
    s, c = np.sin(phi), np.cos(phi)
    H[:, 4] = v * c
    H[:, 5] = v * s
    H[:, 6] = 0.0
    H[:, 7] = phi
    if not jacobian:
        return H, None
    J = np.zeros((n, 8, 6))
    J[:, :4] = circle.jacobian(q, t)
    w = v / rho
    J[:, 4, 3] = -v * s
    J[:, 4, 4] = c - v * s * t / rho
    J[:, 4, 5] = v * s * w * t / rho
    J[:, 5, 3] = v * c
    J[:, 5, 4] = s + v * c * t / rho
    J[:, 5, 5] = -v * c * w * t / rho
    J[:, 7] = J[:, 3]
    return H, J


def _schedule_evaluate(q, t, jacobian: bool = True):
    q = np.asarray(q, float)
    v, wx, wy = float(q[4]), float(q[6]), float(q[7])
    H, J6 = _circle_evaluate(q[:6], t, jacobian)
    phi = H[:, 7]
    s, c = np.sin(phi), np.cos(phi)
    w_par, w_perp = wx * c + wy * s, -wx * s + wy * c
    a, b = v - w_par, -w_perp                    # the air velocity along e_φ and to its right
    H[:, 3] = phi + np.arctan2(b, a)
    if not jacobian:
        return H, None
    n = H.shape[0]
    J = np.zeros((n, 8, 8))
    J[:, :, :6] = J6
    den = a * a + b * b
    # κ = atan2(b, a): dκ = (a db − b da) / (a² + b²), with da = dv − c dw_x − s dw_y − w_⊥ dφ and
    # db = s dw_x − c dw_y + w_∥ dφ.
    dphi = J6[:, 7, :]
    J[:, 3, :6] = dphi * (1.0 + (a * w_par + b * w_perp) / den)[:, None]
    J[:, 3, 4] += -b / den
    J[:, 3, 6] = (a * s + b * c) / den
    J[:, 3, 7] = (b * s - a * c) / den
    return H, J


def _schedule_kinematics(q, t):
    return circle.kinematics(np.asarray(q, float)[:6], t)


@dataclass(frozen=True)
class LoiterModel:
    name: str
    params: tuple[str, ...]
    evaluate: Callable          # (q, t, jacobian=True) -> (H (N, 8), J (N, 8, P) or None)
    kinematics: Callable        # (q, t) -> position, velocity, acceleration, each (N, 3)

    @property
    def size(self) -> int:
        return len(self.params)

    def position_jacobian(self, q, t) -> np.ndarray:
        """∂(x, y, z)/∂q, (N, 3, P): G(t) of the prediction-error covariance G P Gᵀ."""
        return self.evaluate(q, t)[1][:, :3]

    def shift(self, q, dt: float) -> np.ndarray:
        """The parameters of the same flight with the time origin moved to dt (exact: a flow)."""
        out = np.array(q, float)
        out[:4] = self.evaluate(q, [dt], jacobian=False)[0][0, STATE_ROWS]
        return out

    def shift_jacobian(self, q, dt: float) -> np.ndarray:
        """∂ shift(q, dt) / ∂q."""
        M = np.eye(self.size)
        M[:4] = self.evaluate(q, [dt])[1][0, STATE_ROWS]
        return M

    def wind(self, q) -> np.ndarray:
        """The horizontal wind the model carries, (2,) m/s (zero for the circle)."""
        return np.asarray(q[6:8], float) if self.size == 8 else np.zeros(2)

    def feasible(self, q) -> bool:
        """Inside the model's domain: v > 0, ρ ≠ 0 (and for the orbit and the schedule v > |w|)."""
        v, rho = float(q[4]), float(q[5])
        if not (v > 0 and rho != 0 and math.isfinite(v) and math.isfinite(rho)):
            return False
        return self.name not in ("orbit", "schedule") or v > math.hypot(float(q[6]), float(q[7]))


MODELS = {
    "circle": LoiterModel("circle", circle.PARAMS, _circle_evaluate, circle.kinematics),
    "drift": LoiterModel("drift", drift.PARAMS, drift.evaluate, drift.kinematics),
    "orbit": LoiterModel("orbit", orbit.PARAMS, orbit.evaluate, orbit.kinematics),
    "schedule": LoiterModel("schedule", circle.PARAMS + ("wx", "wy"), _schedule_evaluate, _schedule_kinematics),
}


def get(name: str) -> LoiterModel:
    try:
        return MODELS[name]
    except KeyError:
        raise ValueError(f"unknown loiter model {name!r}: one of {', '.join(MODELS)}") from None


@dataclass(frozen=True)
class Path:
    """A loiter model with known parameters as a path in time (what the guidance flies towards)."""

    model: LoiterModel
    q: np.ndarray

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self.model.name == "circle":
            return circle.state_at(self.q, t)
        return self._table.state_at(t)

    def kinematics(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.model.kinematics(self.q, t)

    def rows_at(self, ts) -> np.ndarray:
        """[position; velocity] at many times, shape (len(ts), 6), as state_at gives them one by one."""
        if self.model.name == "circle":
            return np.array([np.concatenate(circle.state_at(self.q, t)[:2]) for t in np.asarray(ts, float)])
        return self._table.rows_at(ts)

    @property
    def _table(self) -> "Table":
        table = self.__dict__.get("_tab")
        if table is None:
            table = Table(self.model, self.q)
            object.__setattr__(self, "_tab", table)
        return table


def path(name: str, q) -> Path:
    return Path(get(name), np.asarray(q, float))


class Table:
    """A loiter's path at scalar times, fast: piecewise cubic Hermite tables of position (with the
    velocity) and velocity (with the acceleration), made chunk by chunk as times are asked for.

    The per-step callers (the judge at the physics rate, the guidance at the control rate) need one
    time at a time; the orbit's exact evaluation solves for the course each call. At step h = 0.1 s
    the interpolation error, h⁴/384 × the fourth derivative (≈ v ω³ for the position), is below
    1e-9 m for a 24 m/s, 500 m loiter.
    """

    def __init__(self, model: LoiterModel, q, step: float = 0.1, chunk: float = 60.0):
        self.model, self.q = model, np.asarray(q, float)
        self.h, self.chunk = step, chunk
        self._per = int(round(chunk / step))
        self._chunks: dict[int, np.ndarray] = {}

    def _coefficients(self, j: int) -> np.ndarray:
        c = self._chunks.get(j)
        if c is None:
            t = j * self.chunk + self.h * np.arange(self._per + 1)
            pos, vel, acc = self.model.kinematics(self.q, t)
            y, dy = np.hstack([pos, vel]), np.hstack([vel, acc]) * self.h
            y0, y1, d0, d1 = y[:-1], y[1:], dy[:-1], dy[1:]
            c = self._chunks[j] = np.stack([y0, d0, 3 * (y1 - y0) - 2 * d0 - d1, 2 * (y0 - y1) + d0 + d1], axis=1)
        return c

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        j = math.floor(t / self.chunk)
        u = (t - j * self.chunk) / self.h
        k = min(int(u), self._per - 1)
        s = u - k
        # On Python floats: the same operations, in the same order, as on the rows as arrays.
        c0, c1, c2, c3 = self._coefficients(j)[k].tolist()
        y = [a + s * (b + s * (c + s * d)) for a, b, c, d in zip(c0, c1, c2, c3)]
        h = self.h
        acc = [(b + s * (2.0 * c + 3.0 * s * d)) / h for b, c, d in zip(c1[3:], c2[3:], c3[3:])]
        return np.array(y[:3]), np.array(y[3:]), np.array(acc)

    def rows_at(self, ts) -> np.ndarray:
        """[position; velocity] at many times, shape (len(ts), 6): state_at's arithmetic elementwise,
        bit for bit (the judge asks for a control period's physics steps at once)."""
        ts = np.asarray(ts, dtype=float)
        j = np.floor(ts / self.chunk)
        u = (ts - j * self.chunk) / self.h
        k = np.minimum(u.astype(int), self._per - 1)
        s = u - k
        out = np.empty((len(ts), 6))
        if j.min() == j.max():          # a control period lies in one chunk but every 60 s
            _rows(self._coefficients(int(j[0])), k, s, out)
            return out
        for jj in np.unique(j):
            at = j == jj
            rows = np.empty((int(at.sum()), 6))
            _rows(self._coefficients(int(jj)), k[at], s[at], rows)
            out[at] = rows
        return out


@jit.kernel
def _rows(c, k, s, out):
    """Table.state_at's position and velocity at the steps k with fractions s, from one chunk's c."""
    for i in range(k.shape[0]):
        for m in range(6):
            out[i, m] = c[k[i], 0, m] + s[i] * (c[k[i], 1, m] + s[i] * (c[k[i], 2, m] + s[i] * c[k[i], 3, m]))
