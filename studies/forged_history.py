"""The forged-history attack, measured.

1. In-process, over seeds: a fake loiter (the true circle moved by an offset, with the broadcasts'
   noise) interleaved with the genuine history, one fake between each two genuine samples; how far
   the estimate moves, and how often the history's consistency check
   (guidance_service/consistency.py) flags it — and how often it flags a genuine history.
2. `roost up` of the scenario with the forger of tests/attacks.py on the network (it hears the
   ground-station port, sends to the guidance service's aircraft port): clean; forged without a
   fleet key, heartbeats during the history only; forged without a fleet key, heartbeats on past
   the true comms loss; forged (unsigned, wrongly signed, replayed) with the fleet key.

    .venv/bin/python studies/forged_history.py [--scenario scenarios/scenario1.yaml] [--offset 60]
                                                   [--seeds 200] [--clean-seeds 2000] [--no-roost-up]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from guidance_service import consistency, estimation, loiter_fit
from roost import scenario, signing, udp
from sitl import history
from tests import attacks
from tests.sitl_support import RoostUp, free_env
from tests.support import PROCESSES, start_process

OFFSETS = (0.0, 1.0, 2.0, 3.0, 5.0, 10.0, 20.0, 60.0)


def in_process(scn, seeds: int, clean_seeds: int) -> None:
    sigma = scn.history.noise_std.vector
    print(f"{scn.name}: fake loiter interleaved with the {scn.history.samples}-sample history, "
          f"consistency check at alpha {consistency.ALPHA:g}")
    for off in OFFSETS:
        n = clean_seeds if off == 0.0 else seeds
        flagged, shift, failed = 0, [], 0
        for seed in range(1, n + 1):
            t, Y = history.measurements(scn, seed)
            if off:
                tf = t[:-1] + 0.5 * np.diff(t)
                t, Y = np.concatenate([t, tf]), np.concatenate([Y, attacks.fake_samples(scn, tf, (0.0, off), seed)])
            try:
                fit = loiter_fit.fit(t, Y, sigma)
            except estimation.EstimationError:
                failed += 1
                continue
            flagged += not consistency.check(t, Y, fit, sigma).consistent
            shift.append(float(np.hypot(*(fit.q[:2] - scn.aircraft.q[:2]))))
        what = "genuine histories flagged (false alarms)" if off == 0.0 else "forged histories flagged"
        print(f"  offset {off:5.1f} m: {what} {flagged}/{n - failed} ({100.0 * flagged / max(1, n - failed):.1f} %), "
              f"estimate centre off the truth by median {np.median(shift):.2f} m, 95th pct "
              f"{np.percentile(shift, 95):.2f} m" + (f", {failed} fits failed" if failed else ""), flush=True)


def attacked_run(path: Path, *, key: bool, forge: bool, heartbeats_until: float, stop_at: float,
                 offset: float) -> tuple[dict, list[int], float]:
    scn = scenario.load(path)
    env = free_env()
    if not key:
        env[signing.FLEET_ENV_KEY] = "off"
    stop, sent = PROCESSES.Event(), PROCESSES.Array("l", 3)
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        with RoostUp(Path(d), path, env=env) as up:
            forger = None
            if forge:
                forger = start_process(attacks.forge_history, scn, udp.parse_endpoint(env["ROOST_GCS_UDP"]),
                                       udp.parse_endpoint(env["ROOST_GUIDANCE_UDP"]), (0.0, offset),
                                       heartbeats_until, stop_at, stop, sent, key)
            try:
                up.wait(timeout=900)
            finally:
                stop.set()
                if forger is not None:
                    forger.join(5)
            s = up.summary if up.summary_path.exists() else {}
        return s, list(sent), time.perf_counter() - t0


def roost_up(path: Path, offset: float) -> None:
    scn = scenario.load(path)
    end = scn.sim.duration
    runs = [("clean (fleet key)", dict(key=True, forge=False, heartbeats_until=0, stop_at=0)),
            ("forged, no fleet key, heartbeats during the history",
             dict(key=False, forge=True, heartbeats_until=scn.history.t_comms_loss, stop_at=scn.history.t_comms_loss + 1)),
            ("forged, no fleet key, heartbeats to the end",
             dict(key=False, forge=True, heartbeats_until=end, stop_at=end)),
            ("forged, fleet key, heartbeats to the end (unsigned + wrong key + replays)",
             dict(key=True, forge=True, heartbeats_until=end, stop_at=end))]
    clean = None
    print(f"roost up {scn.name}, forger {offset:g} m off the true loiter:")
    for name, kw in runs:
        s, sent, wall = attacked_run(path, offset=offset, **kw)
        q = (s.get("estimate") or {}).get("q") or {}
        est = np.array([q.get(k, np.nan) for k in ("x0", "y0", "z0", "psi0", "v", "rho")])
        check = s.get("history_check") or {}
        rejected = ((s.get("links") or {}).get("guidance") or {}).get("aircraft", {}).get("rejected", {})
        print(f"  {name}: {s.get('outcome')} ({s.get('reason') or 'ok'}), miss {s.get('miss_distance')}, "
              f"touchdown {s.get('touchdown_time')}, comms loss detected {s.get('t_comms_loss_detected')}")
        print(f"    estimate x0={est[0]:.2f} y0={est[1]:.2f} rho={est[5]:.2f}; history check consistent "
              f"{check.get('consistent')} (p={check.get('p_value', float('nan')):.2g}, lag-1 z "
              f"{check.get('lag1_z', float('nan')):.1f}); forged sent unsigned/bad-signature/replayed {sent}, "
              f"aircraft link refused {rejected}; {wall:.0f} s wall", flush=True)
        if clean is None:
            clean = (s, est)
        else:
            moved = float(np.hypot(*(est[:2] - clean[1][:2])))
            same = (s.get("outcome") == clean[0].get("outcome") and s.get("touchdown_time") == clean[0].get("touchdown_time")
                    and s.get("miss_distance") == clean[0].get("miss_distance") and np.array_equal(est, clean[1]))
            print(f"    estimate centre {moved:.2f} m from the clean run's; landing identical to the clean run: {same}")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--offset", type=float, default=60.0)
    ap.add_argument("--seeds", type=int, default=200)
    ap.add_argument("--clean-seeds", type=int, default=2000)
    ap.add_argument("--no-roost-up", action="store_true")
    args = ap.parse_args()
    path = Path(args.scenario)
    in_process(scenario.load(path), args.seeds, args.clean_seeds)
    if not args.no_roost_up:
        roost_up(path, args.offset)
    return 0


if __name__ == "__main__":
    sys.exit(main())
