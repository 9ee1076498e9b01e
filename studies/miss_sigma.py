"""Is the predicted miss σ honest over every history, not only those that reach the aircraft?

A campaign's ``miss_ratio`` is over the runs that touched the aircraft, and a drone only touches it
when the aircraft is within its footprint of the predicted pad (15 m on the JSBSim Cub): where the
prediction's error is of that size (moderate turbulence) the misses are a truncated sample and the
ratio says little about the σ. This study flies no drone: per seed it makes the history and the true
aircraft, fits the scenario's estimator, and compares the predicted pad at a touchdown ``--after`` s
after t_w with the true pad (the airframe's, banked), against the pad part of the guidance's predicted
σ (guidance_service.unmodelled: the fit's parameters and the unmodelled motion its misfit reveals)
and against the fit's own σ widened by the Birge ratio √(χ²/dof) (what the guidance reported before).
Beside the ratio of the RMS (its 95 % bootstrap interval over the seeds), per seed: the median of
error ÷ σ (0.67–0.83 for a Gaussian error, along-track-only to isotropic) and the fraction within 2σ
(0.95–0.86), which a heavy tail moves less than it moves the RMS.
The drone's own error at contact (``error_analysis.contact_covariance``) is printed beside it.

    .venv/bin/python studies/miss_sigma.py scenarios/jsbsim_windy_scheduled.yaml --seeds 1-30
    .venv/bin/python studies/miss_sigma.py scenarios/jsbsim_windy_scheduled.yaml --seeds 1-30 \\
        --set aircraft.jsbsim.turbulence=light
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
import yaml
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import loiter_fit, unmodelled
from guidance_service.core import GuidanceConfig, GuidanceCore
from guidance_service.error_analysis import predicted_miss_sigma
from harness import sweep
from sitl import aircraft_path
from sitl.history import measurements


def one(scn, seed: int, t_star: float) -> tuple[float, float, float]:
    """(horizontal error of the predicted pad, its predicted σ, the Birge-widened σ) of one seed."""
    sigma = scn.history.noise_std.vector
    t, Y = measurements(scn, seed)
    fit, _ = loiter_fit.estimate(t, Y, sigma, scn.guidance.estimator)
    off = scn.aircraft.pad_offset
    pad, _ = aircraft_path.from_scenario(scn, seed).pad_at(t_star, off)
    err = float(np.hypot(*(fit.state_at(t_star)[0][:2] - pad[:2])))
    wander = unmodelled.estimate(t, Y, fit, sigma)
    s = unmodelled.horizontal_sigma(unmodelled.prediction_covariance(t, fit, sigma, wander, t_star))
    birge = predicted_miss_sigma(fit.q, fit.cov, t_star, fit.model) * math.sqrt(fit.misfit)
    return err, s, birge


def _ratio(err, sig, rng_seed: int = 1):
    """RMS(err) ÷ RMS(σ) and its 95 % bootstrap interval over the seeds."""
    data = (np.asarray(err), np.asarray(sig))
    f = lambda e, s: np.sqrt(np.mean(e ** 2) / np.mean(s ** 2))
    ci = stats.bootstrap(data, f, paired=True, vectorized=False, n_resamples=2000,
                         random_state=np.random.default_rng(rng_seed)).confidence_interval
    return f(*data), ci.low, ci.high


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="sets", action="append", default=[])
    ap.add_argument("--seeds", default="1-30", help="first-last")
    ap.add_argument("--after", type=float, default=30.0, help="s after t_w of the touchdown (default 30)")
    args = ap.parse_args(argv)
    raw = yaml.safe_load(open(args.scenario))
    scn = sweep.grid(raw, args.scenario, [sweep.parse_set(s) for s in args.sets])[0].scenario
    lo, hi = (int(s) for s in args.seeds.split("-"))
    t_star = scn.mission.t_battery_low + args.after
    rows = [one(scn, seed, t_star) for seed in range(lo, hi + 1)]
    err, sig, birge = (np.array(c) for c in zip(*rows))
    contact = GuidanceCore(GuidanceConfig.from_scenario(scn)).contact_cov
    rms = lambda a: float(np.sqrt(np.mean(a ** 2)))
    print(f"{scn.name} {' '.join(args.sets)}: seeds {lo}-{hi}, touchdown at t = {t_star:.0f} s")
    print(f"pad prediction error RMS {rms(err):.2f} m (median {np.median(err):.2f}, max {err.max():.2f})")
    for name, s in (("predicted sigma (with the unmodelled motion)", sig), ("Birge-widened sigma (before)", birge)):
        r, a, b = _ratio(err, s)
        z = err / s
        print(f"{name}: RMS {rms(s):.2f} m, error / sigma {r:.2f} [95 % bootstrap {a:.2f}, {b:.2f}]; "
              f"per seed: median {np.median(z):.2f}, within 2 sigma {np.mean(z < 2.0):.2f}")
    print(f"drone's own error at contact: {math.sqrt(contact[0, 0] + contact[1, 1]):.2f} m RMS horizontal")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
