"""The work behind `roost history`, `roost estimate`, `roost montecarlo` (README): load, call the
maths, print. One function per command; each takes the argparse namespace and returns an exit status.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from roost import circle, engine, historyio
from roost.errors import InputError

_UNITS = {"x0": "m", "y0": "m", "z0": "m", "psi0": "rad", "v": "m/s", "rho": "m"}


def cmd_history(args) -> int:
    from roost import scenario
    from sitl import history

    scn = scenario.load(args.scenario)
    t, Y = history.measurements(scn, seed=args.seed)
    historyio.write(args.output, t, Y)
    return 0


def _noise_std(text: str) -> np.ndarray:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 4 or not all(math.isfinite(v) and v >= 0 for v in values):
        raise InputError(f"--noise-std: expected 4 comma-separated numbers >= 0 (SX,SY,SZ,SPSI), got {text!r}")
    return np.array(values)


def cmd_estimate(args) -> int:
    from guidance_service import estimation

    sigma = _noise_std(args.noise_std)
    for path in args.files:
        t, Y = historyio.read(path)
        try:
            f = estimation.fit(t, Y, sigma)
        except estimation.EstimationError as exc:
            raise estimation.EstimationError(f"{path}: {exc}") from None
        if args.json:
            print(json.dumps(f.as_dict()), flush=True)
        else:
            print(f"{path}: {t.size} samples, converged in {f.iterations} iterations, "
                  f"chi2/dof = {f.chi2 / f.dof:.3f}")
            for name, value, sd in zip(circle.PARAMS, f.q, f.std):
                print(f"  {name:<5} = {value:14.6f} ± {sd:.6f} {_UNITS[name]}")
            print("  residual rms: " + ", ".join(f"{c} {r:.4g}" for c, r in zip(circle.CHANNELS, f.residual_rms)))
    return 0


def cmd_montecarlo(args) -> int:
    from harness import montecarlo
    from roost import scenario

    scn = scenario.load(args.scenario)
    if args.scheduler:
        engine.connect(args.scheduler).close()      # an unreachable scheduler fails before any work
    summary, spent = montecarlo.run(scn, args.runs, clock=time.perf_counter, scheduler=args.scheduler,
                                    workers=args.jobs or 1)
    out = summary.as_dict()
    out["time_per_fit_ms"] = 1e3 * spent / args.runs
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{scn.name}: {summary.runs} fits of {args.runs} histories, {out['time_per_fit_ms']:.3f} ms per fit")
    print(f"  {'':<5} {'bias':>12} {'std':>12} {'crlb_std':>12} {'var_ratio':>10} {'bias/σ':>8}")
    for name, p in summary.params.items():
        print(f"  {name:<5} {p.bias:12.5g} {p.std:12.5g} {p.crlb_std:12.5g} {p.var_ratio:10.4f} {p.bias_sigma:8.4f}")
    lo, hi = summary.nees_interval
    print(f"  NEES mean {summary.nees_mean:.4f}, 95 % interval [{lo:.4f}, {hi:.4f}]")
    return 0
