"""When the live page gets a frame (gcs.web.Pace): runs at several speeds, folds every 1/rate wall s."""

import pytest

from gcs import web

folds: list[float] = []   # the wall times of the folds of the latest frames()


def frames(speedup: float, seconds: float = 60.0, rate: float = 2.0, events_at=()) -> list[tuple[float, float]]:
    """(wall, sim) of the frames made for a run at ``speedup``, folded every 1/rate wall s (with the
    folds' jitter: every fifth fold late by a tenth of a period); an event at each sim time of ``events_at``."""
    pace, out, wall, k = web.Pace(rate), [], 0.0, 0
    folds.clear()
    while wall < seconds:
        t = wall * speedup
        if pace.due(t, sum(1 for e in events_at if e <= t), wall):
            out.append((wall, t))
        k += 1
        folds.append(wall)
        wall += (1.0 + (0.1 if k % 5 == 0 else 0.0)) / rate
    return out


@pytest.mark.parametrize("speedup", [1.0, 2.0])
def test_a_run_the_page_can_follow_gets_a_frame_at_every_fold(speedup):
    made = frames(speedup)
    # at --speedup 2 and 2 frames per wall s, a frame each 1 s of sim time (the live test's agreement)
    assert [w for w, _ in made] == folds


def test_a_slow_run_gets_a_frame_per_step_of_sim_time():
    made = frames(0.1)
    gaps = [b[1] - a[1] for a, b in zip(made, made[1:])]
    # at a tenth of real time, 0.05 s of sim per fold: a frame at the first fold past each step
    assert min(gaps) >= web.SIM_STEP and max(gaps) < web.SIM_STEP + 0.1 * 1.1 / 2.0
    assert len(made) < 0.3 * len(folds)


@pytest.mark.parametrize("speedup", [5.0, 20.0])
def test_a_fast_run_gets_a_frame_per_wall_second_and_one_at_each_event(speedup):
    made = frames(speedup, events_at=(100.0, 101.0))
    walls = [w for w, _ in made]
    gaps = [b - a for a, b in zip(walls, walls[1:])]
    ev = [w for w, t in made if t >= 100.0][:2]
    # one frame per wall second but at the events, each shown at the first fold after it
    assert all(g >= 0.95 * web.FAST_PERIOD for w, g in zip(walls[1:], gaps) if w not in ev)
    assert len(made) <= 60.0 / web.FAST_PERIOD + 3
    first = next(w for w, t in made if t >= 100.0)
    assert first * speedup - 100.0 < 0.55 * 1.1 * speedup
