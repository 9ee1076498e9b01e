"""Ground and ceiling effect on one rotor (docs/problem.md, octocopter Q3), by the method of images.

Ground (Cheeseman & Bennett, 1955), rotor of radius R at height z above a plane:

    T_IGE / T_OGE = 1 / (1 − (R / 4z)²)

It diverges at z/R = 1/4 and overstates the measured gain well before that, so below
z = ``clip`` · R (default 0.5, where the ratio is 4/3) it is held at its value there; a rotor at or
below the surface gets the clipped value too. Ceiling, a plane at distance z above the rotor, with
two parameters to tune:

    T_ICE / T_OCE = 1 / (1 − (1/k1) (R / (z + k2))²)

held below the same clip height. k1 = 16, k2 = 0 (the defaults) mirror the ground formula.
"""

from __future__ import annotations

from numba.extending import register_jitable as jitable


@jitable
def ground_effect_ratio(z: float, radius: float, clip: float = 0.5) -> float:
    z = max(z, clip * radius)
    r = radius / (4.0 * z)
    return 1.0 / (1.0 - r * r)


def ceiling_effect_ratio(z: float, radius: float, k1: float = 16.0, k2: float = 0.0, clip: float = 0.5) -> float:
    z = max(z, clip * radius)
    r = radius / (z + k2)
    d = 1.0 - r * r / k1
    if d <= 0.0:
        raise ValueError(f"ceiling ratio diverges at z = {z} with k1 = {k1}, k2 = {k2}: raise the clip")
    return 1.0 / d


def rotor_heights(p, R, hubs, surface_down: float):
    """Height (m) of each rotor hub above a horizontal surface at NED depth ``surface_down``.

    p: centre of mass (NED), R: body→world row-major 9-tuple, hubs: body-frame hub positions.
    """
    return [rotor_height(p, R, h, surface_down) for h in hubs]


@jitable
def rotor_height(p, R, h, surface_down):
    return surface_down - (p[2] + R[6] * h[0] + R[7] * h[1] + R[8] * h[2])
