"""The loiter models: Jacobians against finite differences, paths against a direct numerical
integration of their definitions, the flow property, and the calm-air limit (the circle); the
scheduled circle's fit against its Cramér–Rao bound."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from roost import circle, loiter, orbit

Q8 = {
    "drift": np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0, 4.2, -4.2]),
    "orbit": np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0, 4.2, -4.2]),
    "schedule": np.array([500.0, 0.0, 100.0, 1.5707963, 33.0, 500.0, 6.0, -1.5]),
}
T = np.linspace(-60.0, 200.0, 37)


def _fd_jacobian(model, q, t, h=1e-6):
    cols = []
    for j in range(model.size):
        dq = np.zeros(model.size)
        dq[j] = h * max(1.0, abs(q[j]))
        hp = model.evaluate(q + dq, t, jacobian=False)[0]
        hm = model.evaluate(q - dq, t, jacobian=False)[0]
        cols.append((hp - hm) / (2 * dq[j]))
    return np.stack(cols, axis=2)


@pytest.mark.parametrize("name,q", [("circle", np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, -500.0])),
                                    ("drift", Q8["drift"]), ("orbit", Q8["orbit"]),
                                    ("orbit", np.array([10.0, -30.0, 80.0, -2.5, 20.0, -300.0, -9.0, 7.0])),
                                    ("schedule", Q8["schedule"]),
                                    ("schedule", np.array([10.0, -30.0, 80.0, -2.5, 20.0, -300.0, -9.0, 7.0]))])
def test_jacobian_matches_finite_differences(name, q):
    model = loiter.get(name)
    _, J = model.evaluate(q, T)
    Jn = _fd_jacobian(model, q, T)
    scale = np.abs(Jn).max(axis=(0, 2), keepdims=True) + 1.0
    assert np.abs(J - Jn).max() / scale.max() < 1e-6
    assert np.allclose(J, Jn, rtol=1e-5, atol=1e-5 * scale.max())


def test_orbit_path_is_the_integral_of_its_definition():
    """Integrate the autopilot's definition directly — air velocity of length v, ground velocity
    along the circle's tangent — and compare position, velocity and yaw with the closed form."""
    x0, y0, z0, chi0, v, rho, wx, wy = q = np.array([200.0, -100.0, 90.0, 0.7, 22.0, -400.0, 8.0, 5.0])
    cx, cy = x0 - rho * math.sin(chi0), y0 + rho * math.cos(chi0)

    def rhs(_, s):
        x, y = s
        # the tangent direction of the ground circle at (x, y), in the turn's sense
        rx, ry = (x - cx) / rho, (y - cy) / rho
        ex, ey = -ry, rx
        par = wx * ex + wy * ey
        perp = -wx * ey + wy * ex
        vg = par + math.sqrt(v * v - perp * perp)
        return [vg * ex, vg * ey]

    t = np.linspace(0.0, 300.0, 61)
    sol = solve_ivp(rhs, (0.0, 300.0), [x0, y0], t_eval=t, rtol=1e-11, atol=1e-9, method="DOP853")
    H, _ = orbit.evaluate(q, t, jacobian=False)
    assert np.abs(H[:, :2] - sol.y.T).max() < 1e-5
    air = H[:, 4:6] - [wx, wy]
    assert np.allclose(np.hypot(air[:, 0], air[:, 1]), v, rtol=0, atol=1e-9)
    assert np.allclose(circle.wrap_angle(np.arctan2(air[:, 1], air[:, 0]) - H[:, 3]), 0.0, atol=1e-12)
    # it stays on the ground circle
    assert np.allclose(np.hypot(H[:, 0] - cx, H[:, 1] - cy), abs(rho), rtol=0, atol=1e-8)


def test_drift_path_is_the_integral_of_its_definition():
    """Air-relative circle (yaw rate v/ρ, air velocity v along the yaw) plus the wind."""
    x0, y0, z0, psi0, v, rho, wx, wy = q = Q8["drift"]
    t = np.linspace(0.0, 300.0, 61)
    rhs = lambda tt, s: [v * math.cos(s[2]) + wx, v * math.sin(s[2]) + wy, v / rho]
    sol = solve_ivp(rhs, (0.0, 300.0), [x0, y0, psi0], t_eval=t, rtol=1e-11, atol=1e-9, method="DOP853")
    H, _ = loiter.get("drift").evaluate(q, t, jacobian=False)
    assert np.abs(H[:, [0, 1, 3]] - sol.y.T).max() < 1e-5


@pytest.mark.parametrize("name", ["circle", "drift", "orbit", "schedule"])
def test_kinematics_are_derivatives_of_the_path(name):
    model = loiter.get(name)
    q = Q8.get(name, np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0]))
    t = np.linspace(0.0, 200.0, 11)
    h = 1e-3
    pos, vel, acc = model.kinematics(q, t)
    pp, vp, _ = model.kinematics(q, t + h)
    pm, vm, _ = model.kinematics(q, t - h)
    assert np.allclose((pp - pm) / (2 * h), vel, atol=1e-5)
    assert np.allclose((vp - vm) / (2 * h), acc, atol=1e-5)


@pytest.mark.parametrize("name", ["drift", "orbit", "schedule"])
def test_shift_is_a_flow(name):
    """The state at t1 then t2 later is the state at t1 + t2, and the shift's Jacobian is exact."""
    model = loiter.get(name)
    q = Q8[name]
    q1 = model.shift(q, 70.0)
    H_direct, _ = model.evaluate(q, [70.0 + 45.0], jacobian=False)
    H_shift, _ = model.evaluate(q1, [45.0], jacobian=False)
    assert np.allclose(H_direct, H_shift, atol=1e-8)
    M = model.shift_jacobian(q, 70.0)
    Mn = np.stack([(model.shift(q + e, 70.0) - model.shift(q - e, 70.0)) / (2 * e[j])
                   for j, e in enumerate(np.eye(8) * 1e-6 * np.maximum(1, np.abs(q)))], axis=1)
    assert np.allclose(M, Mn, atol=1e-5)


@pytest.mark.parametrize("name", ["drift", "orbit", "schedule"])
def test_calm_air_is_the_circle(name):
    q6 = np.array([500.0, 0.0, 100.0, 1.5707963, 24.0, -500.0])
    H8, _ = loiter.get(name).evaluate(np.r_[q6, 0.0, 0.0], T, jacobian=False)
    H6, _ = loiter.get("circle").evaluate(q6, T, jacobian=False)
    assert np.abs(H8 - H6).max() < 1e-9


def test_orbit_ground_speed_varies_by_the_wind_and_strong_winds_converge():
    for ratio in (0.1, 0.5, 0.8):
        w = 24.0 * ratio
        q = np.array([0.0, 0.0, 100.0, 0.3, 24.0, 500.0, w * math.cos(1.0), w * math.sin(1.0)])
        H, _ = orbit.evaluate(q, np.linspace(0, 400, 401), jacobian=False)
        speed = np.hypot(H[:, 4], H[:, 5])
        assert speed.max() == pytest.approx(24.0 + w, abs=0.05 * w)
        assert speed.min() == pytest.approx(24.0 - w, abs=0.05 * w)
    with pytest.raises(orbit.OrbitError, match="must exceed the wind speed"):
        orbit.evaluate(np.array([0, 0, 100, 0, 10.0, 500, 8.0, 8.0]), [1.0])


def test_schedule_is_the_circle_over_the_ground_with_the_yaw_along_the_air_velocity():
    q = Q8["schedule"]
    t = np.linspace(-50.0, 300.0, 71)
    H, _ = loiter.get("schedule").evaluate(q, t, jacobian=False)
    C, _ = loiter.get("circle").evaluate(q[:6], t, jacobian=False)
    assert np.abs(H[:, [0, 1, 2, 4, 5, 6, 7]] - C[:, [0, 1, 2, 4, 5, 6, 7]]).max() < 1e-9
    air = H[:, 4:6] - q[6:8]
    assert np.allclose(circle.wrap_angle(np.arctan2(air[:, 1], air[:, 0]) - H[:, 3]), 0.0, atol=1e-12)
    assert np.abs(np.diff(H[:, 3])).max() < 1.0          # unwrapped: continuous in t
    assert not loiter.get("schedule").feasible(np.r_[q[:6], 30.0, 20.0])   # no headway into the wind


def test_schedule_fit_attains_the_crlb():
    """Seeded Monte Carlo on the model's own histories (scenario 1's sampling and noise, 6 m/s): each
    parameter's error variance within ±35 % of its bound (the 95 % band of a variance ratio from 120
    runs is about ±25 %), the mean NEES inside its 99 % interval, the wind recovered."""
    from guidance_service import loiter_fit
    from harness import montecarlo
    q = Q8["schedule"]
    sigma = np.array([2.7, 2.7, 1.2, 0.02])
    t = np.linspace(0.0, 130.0, 50)
    clean = loiter.get("schedule").evaluate(q, t, jacobian=False)[0][:, :4]
    crlb = loiter_fit.crlb("schedule", q, t, sigma)
    gen = np.random.default_rng(7)
    errors, nees = [], []
    for _ in range(120):
        Y = clean + gen.standard_normal(clean.shape) * sigma
        Y[:, 3] = circle.wrap_angle(Y[:, 3])
        f = loiter_fit.fit(t, Y, sigma, "schedule")
        e = f.q - q
        e[3] = circle.wrap_angle(e[3])
        errors.append(e)
        nees.append(float(e @ np.linalg.solve(f.cov, e)))
    ratios = np.var(errors, axis=0) / np.diag(crlb)
    assert np.all((0.65 < ratios) & (ratios < 1.35)), ratios
    lo, hi = montecarlo.nees_interval(120, level=0.99, dim=8)
    assert lo < np.mean(nees) < hi
    assert np.abs(np.mean(errors, axis=0)[6:]).max() < 0.05


@pytest.mark.parametrize("name", ["drift", "orbit", "schedule"])
def test_table_interpolates_the_exact_path(name):
    model = loiter.get(name)
    table = loiter.Table(model, Q8[name])
    t = np.r_[np.linspace(-30.0, 250.0, 97), 59.99999, 60.0, 120.05]
    pos, vel, acc = model.kinematics(Q8[name], t)
    got = [table.state_at(float(ti)) for ti in t]
    assert np.abs(np.array([g[0] for g in got]) - pos).max() < 1e-8
    assert np.abs(np.array([g[1] for g in got]) - vel).max() < 1e-8
    assert np.abs(np.array([g[2] for g in got]) - acc).max() < 1e-5
