"""The per-physics-step fast paths compute what the plain code computes, bit for bit: the circle's
scalar path against roost.circle, the judge's reuse of the previous step's end against evaluating
both ends, the point mass's noise drawn per control period against one draw per physics step."""

import numpy as np

from roost import circle, scenario
from sitl.aircraft_path import CirclePath
from sitl.judge import Judge
from sitl.world import DroneWorld
from tests.conftest import SCENARIOS


def test_circle_path_equals_roost_circle_bit_for_bit():
    rng = np.random.default_rng(3)
    for q in ([500.0, 0.0, 100.0, 1.5707963, 24.0, 500.0], [-900.0, 40.0, 300.0, 0.3, 31.0, -250.0]):
        path = CirclePath(q)
        for t in rng.uniform(0, 400, 50):
            for a, b in zip(path.state_at(t), circle.state_at(np.array(q), t)):
                assert np.array_equal(a, b)
            pos, vel, _ = circle.state_at(np.array(q), t)
            pad, pad_vel = path.pad_at(t, 4.0)
            assert np.array_equal(pad, pos + [0, 0, 4.0]) and np.array_equal(pad_vel, vel)


def _plain_check(judge, t0, x0, t1, x1):
    """The judge without its memory of the last step."""
    return Judge(judge.aircraft, judge.pad_offset, judge.pad_radius, judge.footprint_radius,
                 judge.max_touchdown_speed).check(t0, x0, t1, x1)


def test_world_flight_is_the_plain_step_by_step_flight():
    """A sink through the pad's surface: every step's verdict with the judge's memory equals a fresh judge's,
    and the period-wise noise equals step-wise draws from the same stream."""
    scn = scenario.load(SCENARIOS / "scenario1.yaml")
    world = DroneWorld(scn, 5)
    pos, vel = world.judge.aircraft.pad_at(0.0, world.judge.pad_offset)
    world.x = np.concatenate([pos + [0.3, 0.0, 2.0], vel])
    process = np.random.Generator(type(world._process.bit_generator)())
    process.bit_generator.state = world._process.bit_generator.state
    x, t, k = world.x.copy(), 0.0, 0
    verdict = None
    while verdict is None and world.t < 10.0:
        u = np.array([0.0, 0.0, -0.4]) + circle.state_at(scn.aircraft.q, world.t)[2]
        world.command(u, world.t)
        uu = world.effective_command()
        for _ in range(world.substeps):                  # the plain flight, beside the world's
            k += 1
            t1 = k * world.physics_dt                    # as the world counts time
            x1 = world.model.step(x, uu, world.physics_dt, process.standard_normal(6))
            plain = _plain_check(world.judge, t, x, t1, x1)
            x, t = x1, t1
            if plain is not None:
                break
        verdict = world.advance()
        assert np.array_equal(world.x, x) and verdict == plain
    assert verdict is not None and verdict.miss_distance is not None      # it came to contact
