"""What the JSBSim aircraft does to the problem (docs/jsbsim.md): its loiter against the ideal one,
and the estimator's prediction on its history.

Prints three tables for scenarios/jsbsim_loiter.yaml (calm) and scenarios/jsbsim_windy.yaml (6 m/s mean
wind) with its turbulence set to none, light and moderate (the scenario's own), and the same four
cases for the scheduled loiter (scenarios/jsbsim_windy_scheduled.yaml, ``aircraft.jsbsim.hold:
schedule``; its calm case is that scenario without its wind):

  1. the loiter over the first loop after a 10 s settling: deviation from the ground circle (radius)
     and from the altitude, RMS and max; the airspeed's deviation from the commanded one; the ground
     speed's range, and its deviation from the orbit model's V_g(χ) = w_∥ + √(v² − w_⊥²) at the
     flown course (the ideal airspeed-holding loiter in the mean wind); the bank's range;
  2. the estimator on the history of each seed (the broadcasts before comms loss): the model BIC
     chooses, and the horizontal error of the predicted aircraft position 10 s and 30 s after comms
     loss (t_w and t_w + 20 s, where the landing happens) with the predicted σ beside it (RMS over the
     seeds), for ``auto`` and for the circle-only estimator (the scheduled loiter: ``auto`` and the
     schedule model, docs/wind.md);
  3. each hold's tracking error over t = 0 … 200 s from its own ideal path of the same keys started at
     t = 0 — the circle model for the schedule, the orbit model (constant airspeed in the mean wind)
     for the airspeed hold: along the track R·wrap(θ_ideal − θ), across it (radius), altitude; RMS and
     max over the seeds (1 without turbulence, ``--track-seeds`` with), and the airspeed flown;
  4. the airframe's energy budget, what bounds any speed or schedule control: its stall speed and the
     fastest it holds level at full throttle (scenario checks), and at each airspeed the specific
     excess power d(h + V²/2g)/dt at full throttle and at idle (level flight held by the autopilot,
     1 s to 4 s after the throttle step);
  5. the schedule's design choices on the same footing as table 3 (seeds 1 … ``--track-seeds``,
     light and moderate turbulence): the ground speed, and the time constant of the autopilot's wind
     estimate (τ_w), against the along-track error;
  --figure PNG: the along-track error against time of both holds, light and moderate turbulence,
     seeds 1-5 (the picture of table 3);
  --trace SEED: one scheduled flight of that seed (``--turbulence``, default moderate; ``--gains
     k=v,...`` overrides ScheduleGains) every 6 s: along-track and altitude error, airspeed command and
     airspeed, ground speed, throttle, sideslip, and the vertical wind (+ down) at the aircraft.

    .venv/bin/python studies/jsbsim_loiter.py [--seeds 20] [--track-seeds 10] [--only 1,2,3,4,5] [--hold airspeed|schedule|both]
    .venv/bin/python studies/jsbsim_loiter.py --trace 8 [--turbulence moderate] [--gains k_beta_i=0]
    .venv/bin/python studies/jsbsim_loiter.py --figure docs/plots/jsbsim_schedule_tracking.png
"""

from __future__ import annotations

import argparse
import math
from collections import Counter

import numpy as np
import yaml

from guidance_service import loiter_fit
from roost import orbit, scenario
from sitl.history import measurements
from sitl.jsbsim_aircraft import airframe
from sitl.jsbsim_aircraft import autopilot
from sitl.jsbsim_aircraft import path as jpath
from sitl.jsbsim_aircraft.fdm import Airframe

CASES = [("calm", "scenarios/jsbsim_loiter.yaml", None),
         ("6 m/s, no turbulence", "scenarios/jsbsim_windy.yaml", "none"),
         ("6 m/s, light", "scenarios/jsbsim_windy.yaml", "light"),
         ("6 m/s, moderate", "scenarios/jsbsim_windy.yaml", "moderate")]
SCHEDULED = "scenarios/jsbsim_windy_scheduled.yaml"
SCHEDULED_CASES = [("sched., calm", SCHEDULED, "calm"),
                   ("sched., 6 m/s, none", SCHEDULED, "none"),
                   ("sched., 6 m/s, light", SCHEDULED, "light"),
                   ("sched., 6 m/s, moderate", SCHEDULED, "moderate")]
AHEAD = (10.0, 30.0)      # s after comms loss
TRACK = 200.0             # s, the window of table 3


def load(path: str, turbulence: str | None) -> scenario.Scenario:
    raw = yaml.safe_load(open(path))
    if turbulence == "calm":
        raw.pop("wind")
        raw["aircraft"]["jsbsim"]["turbulence"] = "none"
    elif turbulence is not None:
        raw["aircraft"]["jsbsim"]["turbulence"] = turbulence
    return scenario.parse(raw, path)


def _rms(x) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def track_table(cases, seeds: int) -> None:
    print(f"\n3. Tracking error from each hold's ideal path (schedule: circle model; airspeed: orbit model), "
          f"t = 0 … {TRACK:g} s; 1 seed without turbulence, {seeds} with (RMS over all, max over all)")
    print(f"{'case':24s} {'hold':9s} {'along-track m':>15s} {'cross-track m':>15s} {'altitude m':>15s} "
          f"{'airspeed m/s':>13s} {'along, max per seed m':>22s}")
    print(f"{'':24s} {'':9s} {'rms / max':>15s} {'rms / max':>15s} {'rms / max':>15s} {'min..max':>13s} "
          f"{'median (min..max)':>22s}")
    t = np.arange(0.0, TRACK, 0.05)
    for name, scn in cases:
        runs = range(1, (seeds if scn.aircraft.jsbsim.turbulence != "none" else 1) + 1)
        err, va = [[], [], []], []
        for seed in runs:
            f = jpath.fly(scn, seed, duration=TRACK + 1.0)
            for e, x in zip(err, jpath.tracking_errors(scn, f, t)):
                e.append(x)
            va.append(f.airspeed[np.round(t / f.path.h).astype(int)])
        per_seed = [np.abs(e).max() for e in err[0]]
        err = [np.concatenate(e) for e in err]
        va = np.concatenate(va)
        print(f"{name:24s} {scn.aircraft.jsbsim.hold:9s} "
              + " ".join(f"{_rms(e):6.2f} / {np.abs(e).max():6.2f}" for e in err)
              + f" {va.min():6.1f}..{va.max():4.1f} {np.median(per_seed):8.1f} ({min(per_seed):.1f}..{max(per_seed):.1f})")


def loop_table(cases) -> None:
    print("1. The loiter over one loop (t = 10 s ... 10 s + 2π R / v), seed 1")
    print(f"{'case':24s} {'radius dev m':>14s} {'altitude dev m':>15s} {'airspeed dev':>13s} "
          f"{'ground speed m/s':>17s} {'vs orbit model':>15s} {'bank deg':>12s}")
    print(f"{'':24s} {'rms / max':>14s} {'rms / max':>15s} {'rms m/s':>13s} {'min..max':>17s} "
          f"{'rms m/s':>15s} {'min..max':>12s}")
    for name, scn in cases:
        a = scn.aircraft
        loop = 2 * math.pi * abs(a.radius) / a.speed
        f = jpath.fly(scn, scn.seed, duration=10.0 + loop + 1.0)
        lo, path = f.loiter, f.path
        t = np.arange(10.0, 10.0 + loop, 0.05)
        p, v, _ = path.kinematics(t)
        dr = np.hypot(p[:, 0] - lo.cx, p[:, 1] - lo.cy) - lo.radius
        dz = p[:, 2] - lo.altitude
        k = np.round(t / path.h).astype(int)
        dv = f.airspeed[k] - a.speed
        vg = np.hypot(v[:, 0], v[:, 1])
        w = np.zeros(2) if scn.wind is None else scn.wind.mean[:2]
        ideal = orbit._ground_speed(np.arctan2(v[:, 1], v[:, 0]), a.speed, w[0], w[1])[0]
        bank = np.degrees(path.attitude(t)[:, 0])

        def rms(x):
            return float(np.sqrt(np.mean(np.square(x))))
        print(f"{name:24s} {rms(dr):6.2f} / {np.abs(dr).max():5.2f} {rms(dz):7.2f} / {np.abs(dz).max():5.2f} "
              f"{rms(dv):13.2f} {vg.min():8.1f}..{vg.max():4.1f} {rms(vg - ideal):15.2f} "
              f"{bank.min():5.1f}..{bank.max():4.1f}")


def prediction_table(cases, seeds: int) -> None:
    print(f"\n2. Prediction of the aircraft's position from its history, {seeds} seeds: horizontal error RMS "
          f"(predicted σ RMS) at t_loss + {AHEAD[0]:g} s and + {AHEAD[1]:g} s")
    print(f"{'case':24s} {'estimator':9s} {'chosen':22s} " + " ".join(f"{'+%g s' % d:>18s}" for d in AHEAD))
    for name, scn in cases:
        t_pred = scn.history.t_comms_loss + np.array(AHEAD)
        sigma = scn.history.noise_std.vector
        second = "schedule" if scn.aircraft.jsbsim.hold == "schedule" else "circle"
        rows = {m: ([], [], Counter()) for m in ("auto", second)}
        for seed in range(1, seeds + 1):
            t, Y = measurements(scn, seed)
            truth = jpath.from_scenario(scn, seed).kinematics(t_pred)[0]
            for m, (err, sig, chosen) in rows.items():
                fit, _ = loiter_fit.estimate(t, Y, sigma, m)
                pred = fit.kinematics(t_pred)[0]
                cov = fit.position_cov(t_pred)
                err.append(np.hypot(*(pred - truth)[:, :2].T))
                sig.append(np.sqrt(cov[:, 0, 0] + cov[:, 1, 1]))
                chosen[fit.model] += 1
        for m, (err, sig, chosen) in rows.items():
            e = np.sqrt(np.mean(np.square(err), 0))
            s = np.sqrt(np.mean(np.square(sig), 0))
            picks = ", ".join(f"{k} {v}" for k, v in chosen.most_common())
            print(f"{name:24s} {m:9s} {picks:22s} " + " ".join(f"{ei:8.1f} m ({si:5.1f})" for ei, si in zip(e, s)))


def energy_table() -> None:
    scn = load(SCHEDULED, "calm")
    a, spec = scn.aircraft, scn.aircraft.jsbsim
    alt, terrain = scn.origin.alt + a.z0, scn.origin.alt
    print(f"\n4. The {spec.aircraft}'s energy budget at {a.z0:g} m above the ground: stall "
          f"{airframe.stall_speed(spec.aircraft, alt, terrain):.1f} m/s, fastest level at full throttle "
          f"{airframe.max_level_speed(spec.aircraft, alt, terrain):.1f} m/s")
    print(f"{'airspeed m/s':>12s} {'full throttle: P_s m/s':>23s} {'dV/dt m/s²':>11s} {'idle: P_s m/s':>14s} {'dV/dt m/s²':>11s}")
    for v in (24.0, 27.0, 33.0, 39.0):
        row = []
        for throttle in (1.0, 0.0):
            frame = Airframe(spec, scn.origin, np.zeros(3), 1)
            trim = frame.start([a.x0, a.y0, a.z0], a.psi0, v, 0.0)
            straight = autopilot.Loiter(cx=a.x0 + 1e7, cy=a.y0, radius=1e7, direction=-1, altitude=a.z0,
                                        airspeed=v, max_bank=0.5)
            pilot, rec = autopilot.Autopilot(straight, trim), []
            for k in range(int(4.0 / frame.dt)):
                state, _ = frame.read()
                c = pilot(state, frame.dt)
                frame.command(autopilot.Controls(c.aileron, c.elevator, c.rudder, throttle, 0.0))
                frame.step()
                rec.append((k * frame.dt, state.z + state.airspeed ** 2 / (2 * autopilot.G), state.airspeed))
            r = np.array(rec)
            i = int(1.0 / frame.dt)
            row += [(r[-1, 1] - r[i, 1]) / (r[-1, 0] - r[i, 0]), (r[-1, 2] - r[i, 2]) / (r[-1, 0] - r[i, 0])]
        print(f"{v:12.1f} {row[0]:23.2f} {row[1]:11.2f} {row[2]:14.2f} {row[3]:11.2f}")


def design_table(seeds: int) -> None:
    print(f"\n5. The schedule's choices: along-track error over t = 0 … {TRACK:g} s, seeds 1…{seeds}: RMS, and the "
          f"median (max) over seeds of each seed's maximum")
    print(f"{'ground speed':>12s} {'tau_w s':>8s} {'light: rms':>11s} {'median (max)':>16s} {'moderate: rms':>14s} "
          f"{'median (max)':>16s}")
    t = np.arange(0.0, TRACK, 0.05)
    rows = [(vg, None) for vg in (29.0, 31.0, 33.0, 35.0)] + [(33.0, tau) for tau in (2.0, 5.0)]
    for vg, tau in rows:
        gains = None if tau is None else autopilot.ScheduleGains(tau_wind=tau)
        out = []
        for turbulence in ("light", "moderate"):
            raw = yaml.safe_load(open(SCHEDULED))
            raw["aircraft"].update(speed=vg)
            raw["aircraft"]["jsbsim"]["turbulence"] = turbulence
            scn = scenario.parse(raw, SCHEDULED)
            along = [jpath.tracking_errors(scn, jpath.fly(scn, seed, duration=TRACK + 1.0, schedule_gains=gains), t)[0]
                     for seed in range(1, seeds + 1)]
            maxima = [np.abs(a).max() for a in along]
            out.append(f"{_rms(np.concatenate(along)):11.1f} {np.median(maxima):8.1f} ({max(maxima):5.1f})")
        tau_s = autopilot.ScheduleGains().tau_wind if tau is None else tau
        print(f"{vg:12.1f} {tau_s:8.1f} " + " ".join(f"{o:>28s}" for o in out))


def trace(seed: int, turbulence: str, gains: str) -> None:
    scn = load(SCHEDULED, turbulence)
    kw = {k: float(v) for k, v in (item.split("=") for item in gains.split(",") if item)}
    f = jpath.fly(scn, seed, duration=TRACK + 1.0, record_wind=True, schedule_gains=autopilot.ScheduleGains(**kw))
    t = np.arange(0.0, TRACK, 6.0)
    along, _, alt = jpath.tracking_errors(scn, f, t)
    k = np.round(t / f.path.h).astype(int)
    vg = np.hypot(*f.path.kinematics(t)[1][:, :2].T)
    print(f"\nTrace: {SCHEDULED}, turbulence {turbulence}, seed {seed}{', ' + gains if gains else ''}")
    print(f"{'t s':>5s} {'along m':>8s} {'alt m':>6s} {'V_c':>5s} {'V_a':>5s} {'V_g':>5s} {'throttle':>8s} "
          f"{'beta deg':>8s} {'w down m/s':>10s}")
    for i, ki in enumerate(k):
        print(f"{t[i]:5.0f} {along[i]:8.1f} {alt[i]:6.1f} {f.airspeed_command[ki]:5.1f} {f.airspeed[ki]:5.1f} "
              f"{vg[i]:5.1f} {f.throttle[ki]:8.2f} {math.degrees(f.sideslip[ki]):8.2f} {-f.wind[ki, 2]:10.1f}")


def figure(out: str, seeds: int = 5) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    t = np.arange(0.0, TRACK, 0.1)
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, turbulence in enumerate(("light", "moderate")):
        for row, path in enumerate(("scenarios/jsbsim_windy.yaml", SCHEDULED)):
            scn, ax = load(path, turbulence), axes[row, col]
            for seed in range(1, seeds + 1):
                along = jpath.tracking_errors(scn, jpath.fly(scn, seed, duration=TRACK + 1.0), t)[0]
                ax.plot(t, along, lw=1, label=f"seed {seed}")
            hold = scn.aircraft.jsbsim.hold
            ideal = "circle model" if hold == "schedule" else "orbit model"
            ax.set_title(f"{turbulence} turbulence, hold {hold} ({scn.aircraft.speed:g} m/s), from the {ideal}",
                         fontsize=9)
            ax.axhline(0.0, color="k", lw=0.5)
            ax.axvline(scn.history.t_comms_loss, color="grey", ls="--", lw=0.8)
            ax.grid(alpha=0.3)
            ax.set_ylabel("along-track error, m (> 0 behind)", fontsize=8)
    for ax in axes[1]:
        ax.set_xlabel("t, s (dashed: comms loss)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("JSBSim J-3 Cub in 6 m/s wind: airspeed hold (top) against the time schedule (bottom)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    print(f"wrote {out}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--track-seeds", type=int, default=10)
    ap.add_argument("--only", default="1,2,3", help="which tables")
    ap.add_argument("--hold", choices=("airspeed", "schedule", "both"), default="both")
    ap.add_argument("--trace", type=int, metavar="SEED")
    ap.add_argument("--figure", metavar="PNG")
    ap.add_argument("--turbulence", default="moderate", help="the trace's (calm for no wind)")
    ap.add_argument("--gains", default="", help="the trace's ScheduleGains overrides, k=v,...")
    args = ap.parse_args()
    if args.trace is not None:
        trace(args.trace, args.turbulence, args.gains)
        return
    if args.figure:
        figure(args.figure)
        return
    only = set(args.only.split(","))
    cases = [(name, load(path, turb)) for name, path, turb in CASES] if args.hold != "schedule" else []
    scheduled = [(name, load(path, turb)) for name, path, turb in SCHEDULED_CASES] if args.hold != "airspeed" else []
    if "1" in only and cases:
        loop_table(cases)
    if "2" in only:
        prediction_table(cases + scheduled, args.seeds)
    if "4" in only:
        energy_table()
    if "5" in only:
        design_table(args.track_seeds)
    if "3" in only:
        track_table([c for pair in zip(cases or [None] * 4, scheduled or [None] * 4) for c in pair if c],
                    args.track_seeds)


if __name__ == "__main__":
    main()
