"""Where the scheduled JSBSim aircraft is against the history's prediction of it, after comms loss: the
bias the precision landing's first search meets (docs/precision_landing.md, "Where the pad is").

The aircraft alone, no drone: for each seed the scenario's JSBSim loiter is flown
(sitl.jsbsim_aircraft.path.fly), its history drawn (sitl.history, the run's own streams), fitted
with the scenario's estimator (guidance.estimator: schedule) as the guidance fits it, and with the
lag left out (guidance_service.schedule_lag.leading_fit); the true aircraft is compared with each
prediction at ``--times`` (default 140, 160, 180, 200 s), along the predicted ground course (> 0: the
aircraft ahead of the prediction) and across it (> 0: right of it), and normalised by the
σ along the track of the least-squares fit's prediction (guidance_service.unmodelled.prediction_covariance:
the fit's covariance and the misfit's wander), which the precision landing's search takes for both.

Tables, per turbulence (``--turbulence``, default moderate,light,none):
  1. per predictor and time: along-track error mean, RMS, the count ahead of the prediction, the
     normalised error's mean and RMS (1 for an honest σ); cross-track mean, RMS, count to the right;
  2. the cause, per 10 s bin of 0-240 s: the aircraft's along-track error from its own schedule
     (sitl.jsbsim_aircraft.path.tracking_errors, > 0 behind): mean, the share of seeds more than 5 m
     behind and more than 5 m ahead; and the fits' speed and phase against the schedule's.

    .venv/bin/python studies/schedule_lag.py [--scenario scenarios/jsbsim_turbulent_camera.yaml] [--seeds 101-200]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from guidance_service import loiter_fit, schedule_lag, unmodelled
from roost import circle, scenario
from sitl import history
from sitl.jsbsim_aircraft import path as jpath

BINS = np.arange(0.0, 241.0, 10.0)


def load(path: str, turbulence: str) -> scenario.Scenario:
    raw = yaml.safe_load(open(path))
    raw["aircraft"]["jsbsim"]["turbulence"] = turbulence
    return scenario.parse(raw, path)


def seeds(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi or lo) + 1))


def errors(fit, t_hist, Y, sigma, truth: np.ndarray, times: np.ndarray, cov_fit=None):
    """(along, cross, σ_along) of the truth against ``fit``'s prediction at ``times``; σ from
    ``cov_fit``'s prediction covariance (by default ``fit``'s), the misfit's wander included."""
    pos, vel, _ = fit.kinematics(times)
    chi = np.arctan2(vel[:, 1], vel[:, 0])
    d = truth[:, :2] - pos[:, :2]
    along = d[:, 0] * np.cos(chi) + d[:, 1] * np.sin(chi)
    cross = -d[:, 0] * np.sin(chi) + d[:, 1] * np.cos(chi)
    cov_fit = fit if cov_fit is None else cov_fit
    wander = unmodelled.estimate(t_hist, Y, cov_fit, sigma)
    sig = []
    for tk, c in zip(times, chi):
        P = unmodelled.prediction_covariance(t_hist, cov_fit, sigma, wander, float(tk))
        e = np.array([math.cos(c), math.sin(c)])
        sig.append(math.sqrt(max(float(e @ P[:2, :2] @ e), 0.0)))
    return along, cross, np.array(sig)


def fly_seed(scn, seed: int, times: np.ndarray) -> dict:
    f = jpath.fly(scn, seed)
    jpath._cache[jpath._key(scn, seed)] = f.path      # the history reads the same flight
    t, Y = history.measurements(scn, seed)
    sigma = scn.history.noise_std.vector
    fit, _ = loiter_fit.estimate(t, Y, sigma, scn.guidance.estimator)
    lead = schedule_lag.leading_fit(t, Y, sigma, fit)
    keep = ~schedule_lag.lagging(lead, t, Y, sigma) if lead is not fit else np.ones(t.size, bool)
    truth = f.path.kinematics(times)[0]
    out = {"fit": errors(fit, t, Y, sigma, truth, times),
           "leading": errors(lead, t, Y, sigma, truth, times, fit)}
    behind, _, _ = jpath.tracking_errors(scn, f, BINS)
    a = scn.aircraft
    sched = circle.measure((a.x0, a.y0, a.z0, a.psi0, a.speed, a.radius), np.array([130.0, 170.0]))
    phase = {}
    for name, g in (("fit", fit), ("leading", lead)):
        p = g.kinematics(np.array([130.0, 170.0]))[0]
        th_s = np.arctan2(sched[:, 1] - f.loiter.cy, sched[:, 0] - f.loiter.cx)
        th_f = np.arctan2(p[:, 1] - f.loiter.cy, p[:, 0] - f.loiter.cx)
        phase[name] = (float(g.q[4]) - a.speed,
                       f.loiter.direction * f.loiter.radius * circle.wrap_angle(th_s - th_f))
    out.update(behind=behind, phase=phase, dropped=int((~keep).sum()), n=t.size)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="scenarios/jsbsim_turbulent_camera.yaml")
    ap.add_argument("--seeds", default="101-200", help="first-last (the calibration seeds by default)")
    ap.add_argument("--turbulence", default="moderate,light,none")
    ap.add_argument("--times", default="140,160,180,200", help="s")
    args = ap.parse_args(argv)
    times = np.array([float(x) for x in args.times.split(",")])
    ss = seeds(args.seeds)
    start = time.perf_counter()
    for turb in args.turbulence.split(","):
        scn = load(args.scenario, turb)
        runs = [fly_seed(scn, s, times) for s in ss]
        print(f"\n{args.scenario}, turbulence {turb}, seeds {args.seeds} ({len(ss)}): the true aircraft against "
              f"the prediction (along > 0: ahead of it; across > 0: right of it)\n")
        print("| predictor | t s | along mean | along RMS | ahead | along / σ mean | along / σ RMS "
              "| across mean | across RMS | right |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for name in ("fit", "leading"):
            A = np.array([r[name][0] for r in runs])
            C = np.array([r[name][1] for r in runs])
            Z = A / np.array([r[name][2] for r in runs])
            for j, tk in enumerate(times):
                a, c, z = A[:, j], C[:, j], Z[:, j]
                print(f"| {name} | {tk:g} | {a.mean():+.1f} m | {np.sqrt(np.mean(a * a)):.1f} m | "
                      f"{(a > 0).sum()}/{a.size} | {z.mean():+.2f} | {np.sqrt(np.mean(z * z)):.2f} | "
                      f"{c.mean():+.1f} m | {np.sqrt(np.mean(c * c)):.1f} m | {(c > 0).sum()}/{c.size} |")
        B = np.array([r["behind"] for r in runs])
        print(f"\nthe aircraft against its own schedule (> 0: behind it), per time, over the {len(ss)} seeds\n")
        print("| t s | " + " | ".join(f"{b:g}" for b in BINS) + " |")
        print("|---|" + "---|" * len(BINS))
        print("| mean m | " + " | ".join(f"{x:+.1f}" for x in B.mean(0)) + " |")
        print("| > 5 m behind | " + " | ".join(str(int(x)) for x in (B > 5).sum(0)) + " |")
        print("| > 5 m ahead | " + " | ".join(str(int(x)) for x in (B < -5).sum(0)) + " |")
        for name in ("fit", "leading"):
            dv = np.array([r["phase"][name][0] for r in runs])
            ph = np.array([r["phase"][name][1] for r in runs])
            print(f"\n{name}: speed − schedule's {dv.mean():+.3f} m/s (RMS {np.sqrt(np.mean(dv * dv)):.3f}); "
                  f"behind the schedule at 130 s {ph[:, 0].mean():+.1f} m, at 170 s {ph[:, 1].mean():+.1f} m (mean)")
        drop = np.array([r["dropped"] for r in runs])
        print(f"leading fit: samples left out per history {drop.mean():.1f} of {runs[0]['n']} "
              f"(none in {(drop == 0).sum()} of {len(ss)})", flush=True)
    print(f"\n({time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
