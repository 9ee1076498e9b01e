"""The wind the true drone flies in (scenario section ``wind``, docs/scenario.md): pure, seeded, no I/O.

The air's velocity (mission frame, m/s) is a constant mean plus a gust, per axis a first-order
Gauss–Markov process of stationary standard deviation σ and correlation time τ,

    ġ = −g/τ + √(2/τ) σ η,   E[g(t) g(t+s)] = σ² e^{−|s|/τ},

sampled exactly on the physics step h: g_{k+1} = φ g_k + σ √(1 − φ²) n_k with φ = e^{−h/τ}, n_k
standard normal from the run's ``wind`` stream, g_0 drawn from the stationary law (no start-up
transient). The wind is held over each physics step.

The drone feels the wind through the very drag of the point-mass model, which is a drag relative
to the air: v̇ = u − C_d (v − v_wind) + w. The disturbance is therefore the acceleration C_d v_wind
on the point mass and the force m C_d v_wind on the octocopter (whose body already has −m C_d v).
"""

from __future__ import annotations

import math

import numpy as np

from roost import jit


def _walk_coefficients(h: float, std, tau: float) -> tuple[float, np.ndarray]:
    """(φ, σ √(1 − φ²)) of a step of length h."""
    phi = math.exp(-h / tau)
    return phi, np.asarray(std * math.sqrt(1.0 - phi * phi), dtype=float)


@jit.kernel
def _walk(g, phi, a, mean, draws, velocity):
    """velocity[k] = mean + g_k, then g_{k+1} = φ g_k + a n_k with n_k = draws[k]; g in place."""
    for k in range(draws.shape[0]):
        for i in range(g.shape[0]):
            velocity[k, i] = mean[i] + g[i]
            g[i] = phi * g[i] + a[i] * draws[k, i]


def gust_step(g: np.ndarray, h: float, std: np.ndarray, tau: float, n: np.ndarray) -> np.ndarray:
    """One exact step of length h of the Gauss–Markov gust g, with the standard-normal draw n (any
    shapes that broadcast: an ensemble of gusts steps at once)."""
    phi, a = _walk_coefficients(h, std, tau)
    g, a, n = np.broadcast_arrays(np.asarray(g, dtype=float), a, np.asarray(n, dtype=float))
    out = g.astype(float, copy=True).reshape(-1)
    _walk(out, phi, np.ascontiguousarray(a).reshape(-1), np.zeros_like(out),
          np.ascontiguousarray(n).reshape(1, -1), np.empty((1, out.size)))
    return out.reshape(g.shape)


class WindField:
    """The wind of one run: ``velocity`` now, ``advance(h)`` moves it one physics step on."""

    def __init__(self, wind, rng: np.random.Generator):
        self.mean = np.asarray(wind.mean, float)
        self.std = np.asarray(wind.gust_std, float)
        self.tau = float(wind.gust_tau)
        self._rng = rng
        self.gust = self.std * rng.standard_normal(3)

    @property
    def velocity(self) -> np.ndarray:
        return self.mean + self.gust

    def advance(self, h: float) -> None:
        self.gust = gust_step(self.gust, h, self.std, self.tau, self._rng.standard_normal(3))

    def steps(self, h: float, n: int) -> np.ndarray:
        """The air's velocity over the next n physics steps of h, row k held over step k, and the wind
        advanced past them: the same numbers as n × (velocity, advance(h)), the draws taken at once."""
        draws = self._rng.standard_normal((n, 3))
        out = np.empty((n, 3))
        phi, a = _walk_coefficients(h, self.std, self.tau)
        gust = self.gust.copy()
        _walk(gust, phi, np.ascontiguousarray(np.broadcast_to(a, (3,))), self.mean, draws, out)
        self.gust = gust
        return out


def drag_acceleration(drag: float, wind_velocity: np.ndarray) -> np.ndarray:
    """The wind's share of the drag −C_d (v − v_wind): the acceleration C_d v_wind, m/s²."""
    return drag * np.asarray(wind_velocity, float)
