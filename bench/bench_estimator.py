"""Per-fit time and accuracy of our estimator against scipy.optimize.least_squares(method="lm").

Both sides read the same history CSV files with the same reader (harness.historyio.read) and start
from the same initial guess (ours computes it inside estimation.fit; scipy's side calls
estimation.initial_guess, the same computation); scipy gets the same whitened, heading-wrapped
residuals and the analytic Jacobian from roost.circle (its strongest configuration), parametrised by q
at t = 0 as the problem is stated, with its default tolerances. Ours also returns the covariance,
per-channel residuals and χ²; scipy's side only the estimate. Timings are wall-clock, for each file the best of a
few repeats (each repeat runs each side over all the files, the sides alternating), averaged over the
files, measured in this run.

    .venv/bin/python bench/bench_estimator.py [--histories 200] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from guidance_service import estimation
from harness import montecarlo
from roost import circle, scenario
from harness import historyio
from sitl import history

ROOT = Path(__file__).resolve().parent.parent


def scipy_fit(path, sigma):
    t, Y = historyio.read(path)
    q0 = estimation.initial_guess(t, Y, sigma[3])
    fun, jac = _lm_problem(t, Y, sigma)
    res = least_squares(fun, q0, jac=jac, method="lm")
    q = res.x.copy()
    q[3] = circle.wrap_angle(q[3])
    return q, float(res.fun @ res.fun)


def ours_fit(path, sigma):
    t, Y = historyio.read(path)
    f = estimation.fit(t, Y, sigma)
    return f.q, f.chi2


def _lm_problem(t, Y, sigma):
    w = 1.0 / sigma

    def fun(q):
        r = Y - circle.measure(q, t)
        r[:, 3] = circle.wrap_angle(r[:, 3])
        return (r * w).ravel()

    def jac(q):                       # of the residual y − h(q): minus the model's Jacobian
        return (circle.jacobian(q, t) * -w[None, :, None]).reshape(-1, 6)

    return fun, jac


def parts(paths, sigma, repeats):
    """Where the time goes (ms per history): CSV read, initial guess, and each solver alone from
    the guess (histories already in memory)."""
    data = [historyio.read(p) for p in paths]
    guesses = [estimation.initial_guess(t, Y, sigma[3]) for t, Y in data]
    problems = [_lm_problem(t, Y, sigma) for t, Y in data]
    steps = {
        "read": lambda j: historyio.read(paths[j]),
        "guess": lambda j: estimation.initial_guess(*data[j], sigma[3]),
        "ours_solve": lambda j: estimation.fit(*data[j], sigma, q0=guesses[j]),
        "scipy_solve": lambda j: least_squares(*problems[j][:1], guesses[j], jac=problems[j][1], method="lm"),
    }
    best, _ = _best_per_item(list(steps.values()), len(paths), repeats)
    return {k: 1e3 * b for k, b in zip(steps, best)}


def timed(fns, paths, sigma, repeats):
    """Time per fit of each of ``fns`` over ``paths`` (see :func:`_best_per_item`), and each one's
    results."""
    return _best_per_item([lambda j, fn=fn: fn(paths[j], sigma) for fn in fns], len(paths), repeats)


def _best_per_item(fns, n, repeats):
    """Mean over items 0..n−1 of each function's best of ``repeats`` wall-clock runs on that item,
    and each function's results. Each repeat runs each function over all the items in turn (as a
    batch of fits runs); the functions alternate within every repeat, their order reversed from one
    repeat to the next, so that all see the same machine load; taking each item's best separately
    keeps a moment of load on a shared machine from spoiling a whole repeat."""
    best = np.full((len(fns), n), np.inf)
    out = [[None] * n for _ in fns]
    clock = time.perf_counter
    for r in range(repeats):
        order = list(enumerate(fns)) if r % 2 == 0 else list(enumerate(fns))[::-1]
        for i, fn in order:
            row, res = best[i], out[i]
            for j in range(n):
                start = clock()
                res[j] = fn(j)
                elapsed = clock() - start
                if elapsed < row[j]:
                    row[j] = elapsed
    return best.mean(axis=1).tolist(), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--histories", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args()
    base = scenario.load(ROOT / "scenarios" / "scenario1.yaml")
    print("Whole fit per history file, CSV parsing included on both sides:")
    print("  ours:  historyio.read -> estimation.fit (initial guess, Gauss-Newton/LM, covariance)")
    print("  scipy: historyio.read -> estimation.initial_guess -> least_squares(method='lm', "
          "jac=circle.jacobian, default tolerances)")
    print(f"{'N':>4} {'ours ms':>9} {'scipy ms':>9} {'speed-up':>9} {'rms err/σ ours':>15} "
          f"{'rms err/σ scipy':>16} {'max|Δq|/σ':>10} {'χ² ours≤scipy':>14}")
    breakdown = {}
    with tempfile.TemporaryDirectory() as tmp:
        for n in (50, 150):
            scn = scenario.parse({**scenario.to_dict(base), "history": {
                **scenario.to_dict(base)["history"], "samples": n}}, f"scenario1, N={n}")
            sigma = scn.history.noise_std.vector
            paths, bound = [], None
            for k in range(args.histories):
                t, Y = history.measurements(scn, seed=montecarlo.run_seed(scn.seed, k))
                p = Path(tmp) / f"h{n}_{k}.csv"
                historyio.write(p, t, Y)
                paths.append(p)
                bound = estimation.crlb(scn.aircraft.q, t, sigma) if bound is None else bound
            sd = np.sqrt(np.diag(bound))
            (t_ours, t_scipy), (res_ours, res_scipy) = timed((ours_fit, scipy_fit), paths, sigma, args.repeats)
            q_o = np.array([q for q, _ in res_ours])
            q_s = np.array([q for q, _ in res_scipy])
            e_o = montecarlo.error(q_o, scn.aircraft.q) / sd
            e_s = montecarlo.error(q_s, scn.aircraft.q) / sd
            diff = np.abs(montecarlo.error(q_o, q_s)) / sd
            c_o = np.array([c for _, c in res_ours])
            c_s = np.array([c for _, c in res_scipy])
            no_worse = np.mean(c_o <= c_s * (1 + 1e-12))
            print(f"{n:4d} {1e3 * t_ours:9.3f} {1e3 * t_scipy:9.3f} {t_scipy / t_ours:9.2f} "
                  f"{np.sqrt(np.mean(e_o ** 2)):15.4f} {np.sqrt(np.mean(e_s ** 2)):16.4f} "
                  f"{diff.max():10.2e} {100 * no_worse:13.1f}%")
            breakdown[n] = parts(paths, sigma, args.repeats)
    print("\nParts, ms per history (solvers alone, from the same guess, data in memory):")
    print(f"{'N':>4} {'read':>8} {'guess':>8} {'ours':>8} {'scipy':>8} {'speed-up':>9}")
    for n, p in breakdown.items():
        print(f"{n:4d} {p['read']:8.3f} {p['guess']:8.3f} {p['ours_solve']:8.3f} {p['scipy_solve']:8.3f} "
              f"{p['scipy_solve'] / p['ours_solve']:9.2f}")


if __name__ == "__main__":
    main()
