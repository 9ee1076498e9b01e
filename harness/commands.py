"""The work behind `roost history`, `roost estimate`, `roost montecarlo` (README): load, call the
maths, print. One function per command; each takes the argparse namespace and returns an exit status.
"""

from __future__ import annotations

import json
import math
import time

import numpy as np

from roost import loiter

from harness import engine, historyio
from roost.errors import InputError

_UNITS = {"x0": "m", "y0": "m", "z0": "m", "psi0": "rad", "v": "m/s", "rho": "m", "wx": "m/s", "wy": "m/s"}


def cmd_history(args) -> int:
    from harness import scenarios
    from sitl import history

    scn = scenarios.load(args.scenario)
    t, Y = history.measurements(scn, seed=args.seed)
    historyio.write(args.output, t, Y)
    return 0


def _noise_std(text: str) -> np.ndarray:
    parts = text.split(",")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (4, 7) or not all(math.isfinite(v) and v >= 0 for v in values):
        raise InputError(f"--noise-std: expected 4 comma-separated numbers >= 0 (SX,SY,SZ,SPSI), or 7 with the "
                         f"velocity's (…,SVX,SVY,SVZ), got {text!r}")
    return np.array(values)


def _times(text: str | None) -> list[float]:
    if not text:
        return []
    try:
        values = [float(p) for p in text.split(",")]
    except ValueError:
        values = []
    if not values or not all(math.isfinite(v) for v in values):
        raise InputError(f"--at: expected comma-separated times in s, got {text!r}")
    return values


def cmd_estimate(args) -> int:
    from guidance_service import estimation, loiter_fit

    sigma = _noise_std(args.noise_std)
    at = _times(args.at)
    for path in args.files:
        t, Y = historyio.read(path)
        if sigma.size == 7 and Y.shape[1] != 7:
            raise InputError(f"{path}: --noise-std has the velocity's sigma but the file has no vx,vy,vz columns")
        if sigma.size == 4:
            Y = Y[:, :4]                      # velocity columns without their sigma: not used
        try:
            f, sel = loiter_fit.estimate(t, Y, sigma, args.model)
        except estimation.EstimationError as exc:
            raise estimation.EstimationError(f"{path}: {exc}") from None
        predictions = [{"t": ti, "position": f.state_at(ti)[0].tolist(), "cov": f.position_cov([ti])[0].tolist()}
                       for ti in at]
        if args.json:
            out = f.as_dict()
            if sel is not None:
                out["selection"] = sel.as_dict()
            if at:
                out["predictions"] = predictions
            print(json.dumps(out), flush=True)
            continue
        print(f"{path}: {t.size} samples, model {f.model}, converged in {f.iterations} iterations, "
              f"chi2/dof = {f.chi2 / f.dof:.3f}")
        if sel is not None:
            print(f"  models ({loiter_fit.CRITERION} = chi2 + k ln n, smallest chosen): " + ", ".join(
                f"{k} chi2 {v.chi2:.1f} {loiter_fit.CRITERION} {v.bic:.1f}" for k, v in sel.fits.items())
                + "".join(f", {k} failed: {why}" for k, why in sel.failed.items()))
        for name, value, sd in zip(f.params, f.q, f.std):
            print(f"  {name:<5} = {value:14.6f} ± {sd:.6f} {_UNITS[name]}")
        print("  residual rms: " + ", ".join(f"{c} {r:.4g}" for c, r in zip(loiter.CHANNELS, f.residual_rms)))
        for p in predictions:
            sd = np.sqrt(np.diag(p["cov"]))
            print(f"  at t = {p['t']:g} s: position " + ", ".join(f"{v:.2f}" for v in p["position"])
                  + " m ± " + ", ".join(f"{v:.2f}" for v in sd) + " m")
    return 0


def cmd_montecarlo(args) -> int:
    from harness import montecarlo
    from harness import scenarios

    scn = scenarios.load(args.scenario)
    if args.scheduler:
        engine.connect(args.scheduler).close()      # an unreachable scheduler fails before any work
    summary, spent = montecarlo.run(scn, args.runs, clock=time.perf_counter, scheduler=args.scheduler,
                                    workers=args.jobs or 1, model=args.model, select=args.select)
    out = summary.as_dict()
    out["time_per_fit_ms"] = 1e3 * spent / args.runs
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"{scn.name}: {summary.runs} fits of model {summary.model} to {args.runs} histories, "
          f"{out['time_per_fit_ms']:.3f} ms per fit")
    print(f"  {'':<5} {'bias':>12} {'std':>12} {'crlb_std':>12} {'var_ratio':>10} {'bias/σ':>8}")
    for name, p in summary.params.items():
        print(f"  {name:<5} {p.bias:12.5g} {p.std:12.5g} {p.crlb_std:12.5g} {p.var_ratio:10.4f} {p.bias_sigma:8.4f}")
    lo, hi = summary.nees_interval
    print(f"  NEES mean {summary.nees_mean:.4f}, 95 % interval [{lo:.4f}, {hi:.4f}]")
    if summary.chosen is not None:
        print("  automatic choice: " + ", ".join(f"{k} {n}" for k, n in sorted(summary.chosen.items())))
    return 0
