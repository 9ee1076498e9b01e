"""The aircraft's measurement history: what it broadcasts before comms loss (docs/scenario.md, `history`).

One function makes it for everyone — the aircraft simulator process, `roost history`, the Monte Carlo
and the in-process closed loop — so for a given seed they all see the very same samples.
"""

from __future__ import annotations

import numpy as np

from roost import circle, rng
from sitl import aircraft_path
from roost.scenario import Scenario


def sample_times(scn: Scenario, gen: np.random.Generator | None = None) -> np.ndarray:
    """N times evenly spaced on [t_start, t_comms_loss]; with ``history.jitter`` each interior time moves
    by U(−jitter, +jitter) × the spacing (the ends stay, so the span is the scenario's)."""
    h = scn.history
    t = np.linspace(h.t_start, h.t_comms_loss, h.samples)
    if h.jitter > 0:
        gen = gen if gen is not None else rng.stream(scn.seed, "history.times")
        dt = (h.t_comms_loss - h.t_start) / (h.samples - 1)
        t[1:-1] += gen.uniform(-h.jitter, h.jitter, h.samples - 2) * dt
    return t


def measurements(scn: Scenario, seed: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(t, Y): sample times and noisy [x, y, z, ψ] rows, ψ wrapped to (−π, π] as a receiver sees it;
    with ``history.noise_std.vx, vy, vz`` also the noisy ground velocity [v_x, v_y, v_z] (N, 7).
    The velocity noise has its own stream, so the position and heading draws do not depend on it."""
    seed = scn.seed if seed is None else seed
    t = sample_times(scn, rng.stream(seed, "history.times"))
    path = aircraft_path.from_scenario(scn, seed)
    noise = scn.history.noise_std
    pos, vel, _ = path.kinematics(t)
    Y = np.empty((t.size, 7 if noise.has_velocity else 4))
    Y[:, :3] = pos
    Y[:, 3] = path.attitude(t)[:, 2]
    Y[:, :4] += rng.stream(seed, "history.noise").standard_normal((t.size, 4)) * noise.vector[:4]
    Y[:, 3] = circle.wrap_angle(Y[:, 3])
    if noise.has_velocity:
        Y[:, 4:] = vel + rng.stream(seed, "history.velocity_noise").standard_normal((t.size, 3)) * noise.vector[4:]
    return t, Y
