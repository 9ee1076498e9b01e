"""The landing planner and phase machine: the transfer is exact, feasible and (nearly) shortest."""

import numpy as np
import pytest
from scipy.linalg import expm

from guidance_service import guidance, landing
from roost import circle, loiter, scenario
from roost.pointmass import PointMass
from tests.support import SCENARIOS


@pytest.fixture
def setup():
    s = scenario.load(SCENARIOS / "scenario1.yaml")
    model = PointMass(s.drone.drag, 0.0)
    cfg = landing.LandingConfig(pad_offset=s.aircraft.pad_offset, drag=s.drone.drag, accel_limit=s.drone.accel_limit)
    return s, model, cfg


@pytest.mark.parametrize("drag", [0.0, 0.1, 0.7])
def test_transfer_reaches_its_target_exactly(drag):
    model = PointMass(drag, 0.0)
    d0 = np.array([-480.0, 30.0, 6.0, -20.0, 12.0, 0.0])
    dT = np.array([0.0, 0.0, 0.0, 0.0, 0.0, -0.5])
    u0 = np.tile([1.0, -2.0, 0.5], (80, 1))
    for p in (landing.plan_transfer(10.0, d0, dT, 25.0, drag),                 # minimum energy
              landing.plan_transfer(10.0, d0, dT, 25.0, drag, u0=u0)):       # minimum peak |u0 + w|
        # Integrate δ̇ = Aδ + Bw with the plan's own w (exact ZOH steps, 50 per segment).
        x, dt = d0.copy(), 25.0 / 80 / 50
        for k in range(4000):
            x = model.step(x, p.control((k + 0.5) * dt)[0], dt)
            if k == 1733:
                assert np.allclose(x, p.state((k + 1) * dt), atol=1e-8)   # state() is the solution
        assert np.allclose(x, dT, atol=1e-8)
        assert np.allclose(p.state(0.0), d0, atol=1e-9) and np.allclose(p.state(25.0), dT, atol=1e-8)


def test_minimum_peak_plan_flattens_the_command():
    drag = 0.1
    d0 = np.array([-480.0, 30.0, 6.0, -20.0, 12.0, 0.0])
    energy = landing.plan_transfer(0.0, d0, np.zeros(6), 25.0, drag)
    peak = landing.plan_transfer(0.0, d0, np.zeros(6), 25.0, drag, u0=np.zeros((80, 3)))
    m_energy = np.linalg.norm(energy.w, axis=1)
    m_peak = np.linalg.norm(peak.w, axis=1)
    assert m_peak.max() < 0.75 * m_energy.max()            # Chebyshev beats least squares on the peak
    assert m_peak.min() > 0.9 * m_peak.max() or np.mean(m_peak > 0.95 * m_peak.max()) > 0.8  # near bang-bang


def test_plan_is_feasible_and_nearly_shortest(setup):
    s, model, cfg = setup
    L = landing.Lander(cfg, guidance.lqr_gain(model), s.drone.position)
    x0 = np.concatenate([s.drone.position, np.zeros(3)])
    plan = L.start_landing(140.0, x0, loiter.path("circle", s.aircraft.q))

    d0 = np.concatenate([plan.delta0[:, 0], plan.delta0[:, 1]])
    dT = np.concatenate([plan.target[:, 0], plan.target[:, 1]])

    def peak(T):   # on a finer grid than the planner's own
        u0 = landing.feedforward_samples(loiter.path("circle", s.aircraft.q), 140.0, T, cfg.drag)
        return landing.peak_command(landing.plan_transfer(140.0, d0, dT, T, cfg.drag, u0), loiter.path("circle", s.aircraft.q), 400)

    limit = cfg.plan_margin * cfg.accel_limit
    assert peak(plan.horizon) <= limit * 1.01
    assert peak(0.97 * plan.horizon) > limit
    assert 10.0 < plan.horizon < 25.0


def test_noise_free_landing_touches_down_on_the_pad_slowly(setup):
    s, model, cfg = setup
    q = s.aircraft.q
    L = landing.Lander(cfg, guidance.lqr_gain(model), s.drone.position)
    x = np.concatenate([s.drone.position, np.zeros(3)])
    t, dt = 0.0, 0.02
    while t < 140.0:                        # hold: stays at the start point
        x = model.step(x, L.command(t, x), dt)
        t += dt
    assert np.linalg.norm(x[:3] - s.drone.position) < 1e-6 and L.phase == landing.HOLD
    L.start_landing(t, x, loiter.path("circle", q))
    umax = 0.0
    while t < 200.0:
        u = L.command(t, x)
        umax = max(umax, np.linalg.norm(u))
        x = model.step(x, u, dt)
        t += dt
        pos, vel, _ = circle.state_at(q, t)
        rel = x[:3] - pos - [0, 0, cfg.pad_offset]
        if rel[2] <= 0:
            break
    assert np.hypot(rel[0], rel[1]) < 0.05
    assert abs(np.linalg.norm(x[3:] - vel) - cfg.descent_rate) < 0.05
    assert t - 140.0 < 35.0 and umax <= cfg.accel_limit + 1e-9
    assert L.phase == landing.DESCENT


def test_the_reference_on_floats_is_the_plans_state_and_control():
    """Plan.reference (the per-tick path) against the matrix exponential of the per-axis model and the
    array path's segments, at random τ (and outside [0, T], where both hold the ends)."""
    g = np.random.default_rng(5)
    d0 = np.array([-480.0, 30.0, 6.0, -20.0, 12.0, 0.0])
    for drag in (0.0, 0.1):
        p = landing.plan_transfer(3.0, d0, np.zeros(6), 25.0, drag, u0=np.tile([1.0, -2.0, 0.5], (80, 1)))
        a = np.array([[0.0, 1.0], [0.0, -drag]])
        for tau in np.r_[g.uniform(0.0, 25.0, 40), -1.0, 0.0, 25.0, 30.0]:
            delta, w = p.reference(tau)
            assert w == p.control(tau)[0].tolist()
            k = min(int(np.clip(tau, 0, 25.0) / (25.0 / 80)), 79)
            s = np.clip(tau, 0, 25.0) - k * 25.0 / 80
            aug = np.zeros((3, 3))
            aug[:2, :2], aug[1, 2] = a, 1.0    # [[a, b], [0, 0]]: e^{aug s} holds e^{as} and the step response
            E = expm(aug * s)
            per_axis = p.nodes[k] @ E[:2, :2].T + np.outer(p.w[k], E[:2, 2])
            np.testing.assert_allclose(delta, np.r_[per_axis[:, 0], per_axis[:, 1]], rtol=1e-10, atol=1e-9)
            np.testing.assert_array_equal(p.state(tau), delta)


def test_the_hover_reference_feeds_forward_the_pads_motion(setup):
    s, model, cfg = setup
    L = landing.Lander(cfg, guidance.lqr_gain(model), s.drone.position)
    path = loiter.path("circle", s.aircraft.q)
    for t in (0.0, 37.3, 140.0):
        x, u0 = L.hover_reference(path, t, 1.5, sink=0.4)
        pos, vel, acc = path.state_at(t)
        vel = vel + [0.0, 0.0, -0.4]
        np.testing.assert_array_equal(x, np.r_[pos + [0.0, 0.0, cfg.pad_offset + 1.5], vel])
        np.testing.assert_array_equal(u0, guidance.feedforward(vel, acc, cfg.drag))


def _lawson_numpy(d0, dT, horizon, drag, u0, K=80, iterations=60):
    """plan_transfer's iteration as numpy matrix formulas: the compiled kernel's reference."""
    a = np.array([[0.0, 1.0], [0.0, -drag]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[1, 2] = a, 1.0
    E1 = expm(aug * horizon / K)
    phi, gam = E1[:2, :2], E1[:2, 2]
    M = np.array([np.linalg.matrix_power(phi, K - 1 - k) @ gam for k in range(K)])
    E = (dT - d0 @ np.linalg.matrix_power(phi, K).T).T + M.T @ u0
    rho = np.full(K, 1.0 / K)
    for _ in range(iterations):
        Minv = M / rho[:, None]
        z = Minv @ np.linalg.solve(M.T @ Minv, E)
        rho = rho * np.maximum(np.linalg.norm(z, axis=1), 1e-12)
        rho /= rho.sum()
    w = z - u0
    nodes = [d0]
    for k in range(K):
        nodes.append(nodes[-1] @ phi.T + np.outer(w[k], gam))
    return w, np.array(nodes)


@pytest.mark.parametrize("drag", [0.0, 0.1, 0.7])
def test_the_compiled_lawson_iteration_is_the_matrix_formulas(drag):
    g = np.random.default_rng(int(10 * drag))
    for _ in range(5):
        d0, dT = g.normal(0, 50, 6), g.normal(0, 2, 6)
        T = g.uniform(4.0, 60.0)
        u0 = g.normal(0, 2, (80, 3))
        p = landing.plan_transfer(0.0, d0, dT, T, drag, u0)
        w, nodes = _lawson_numpy(landing._axes(d0), landing._axes(dT), T, drag, u0)
        scale = np.abs(w).max()
        np.testing.assert_allclose(p.w, w, rtol=1e-12, atol=1e-13 * scale)
        np.testing.assert_allclose(p.nodes, nodes, rtol=1e-12, atol=1e-13 * np.abs(nodes).max())
