"""Ground and ceiling effect: the formula, its clip, and its action on the vehicle near a surface."""

import numpy as np
import pytest

from sitl.octocopter import aero
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.rigidbody import GRAVITY
from sitl.octocopter.vehicle import Octocopter


def test_cheeseman_bennett_values_and_clip():
    R = 0.1
    assert aero.ground_effect_ratio(R, R) == pytest.approx(16 / 15)
    assert aero.ground_effect_ratio(2 * R, R) == pytest.approx(1 / (1 - 1 / 64))
    assert aero.ground_effect_ratio(100 * R, R) == pytest.approx(1.0, abs=1e-5)
    # Held at its z = 0.5 R value (4/3) below the clip, including at and under the surface.
    for z in (0.5 * R, 0.3 * R, 0.25 * R, 0.0, -R):
        assert aero.ground_effect_ratio(z, R) == pytest.approx(4 / 3)
    assert aero.ground_effect_ratio(0.3 * R, R, clip=0.26) == pytest.approx(1 / (1 - (1 / 1.2) ** 2))
    zs = np.linspace(0.5 * R, 5 * R, 50)
    assert np.all(np.diff([aero.ground_effect_ratio(z, R) for z in zs]) < 0)


def test_ceiling_ratio_and_its_parameters():
    R = 0.1
    # Defaults k1 = 16, k2 = 0 mirror the ground formula.
    for z in (0.6 * R, R, 3 * R):
        assert aero.ceiling_effect_ratio(z, R) == pytest.approx(aero.ground_effect_ratio(z, R))
    assert aero.ceiling_effect_ratio(R, R, k1=4.0, k2=0.1) == pytest.approx(1 / (1 - 0.25 * (R / (R + 0.1)) ** 2))
    with pytest.raises(ValueError):
        aero.ceiling_effect_ratio(R, R, k1=0.5, k2=0.0)


def test_rotor_heights_follow_the_attitude():
    hubs = [(0.25, 0.0, 0.0), (-0.25, 0.0, 0.0)]
    level = (1, 0, 0, 0, 1, 0, 0, 0, 1)
    assert aero.rotor_heights((0, 0, -1.0), level, hubs, 0.0) == pytest.approx([1.0, 1.0])
    s, c = np.sin(0.2), np.cos(0.2)
    pitched = (c, 0, s, 0, 1, 0, -s, 0, c)  # nose up: the front hub rises
    h = aero.rotor_heights((0, 0, -1.0), pitched, hubs, 0.0)
    assert h[0] == pytest.approx(1.0 + 0.25 * s) and h[1] == pytest.approx(1.0 - 0.25 * s)


def test_ground_effect_lifts_the_vehicle_and_the_observer_sees_it():
    # Rotors one radius above the landing surface, rotor speeds trimmed for free air: the thrust is
    # 16/15 of the weight, so the vehicle starts to rise at g/15 and the observer (blind to ground
    # effect) reports an upward external force of m g / 15.
    p = DEFAULTS
    v = Octocopter(p, drag=0.0)
    v.reset([0.0, 0.0, 10.0], [0.0, 0.0, 0.0])
    surface = 10.0 - p.rotor_radius
    v.step(np.zeros(3), 0.0, 0.01, surface_height=surface)
    assert v.velocity[2] / 0.01 == pytest.approx(GRAVITY / 15, rel=0.02)
    for _ in range(600):  # keep the rotors one radius above the surface as the vehicle rises
        v.step(np.zeros(3), 0.0, 0.001, surface_height=v.position[2] - p.rotor_radius)
    assert v.estimated_force_mission[2] == pytest.approx(p.mass * GRAVITY / 15, rel=0.02)
    # Without the surface nothing of that happens.
    w = Octocopter(p, drag=0.0)
    w.reset([0.0, 0.0, 10.0], [0.0, 0.0, 0.0])
    w.step(np.zeros(3), 0.0, 0.61)
    assert abs(w.velocity[2]) < 1e-9 and abs(w.estimated_force_mission[2]) < 1e-9
