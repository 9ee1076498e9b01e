"""Numbers and figures of docs/octocopter.md: Q1 allocation, Q2 comparison, Q3 ground effect, Q4
wrench observer, Q5 climb-and-yaw. Prints every number the doc quotes and writes the PNGs.

    .venv/bin/python -m sitl.octocopter.report [--out docs/octocopter] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np

from roost import rng
from sitl.octocopter import aero, allocation, demo, sim, trajectories
from sitl.octocopter.params import DEFAULTS
from sitl.octocopter.rigidbody import GRAVITY

LAWS = ("geometric", "hierarchical", "passivity")
GYRO_NOISE = 0.01  # rad/s per sample, for the noisy singularity cases


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def q1_allocation() -> dict:
    p = DEFAULTS
    A = allocation.matrix(allocation.rotor_table("plus", p.arm_length), p.thrust_coefficient, p.torque_coefficient)
    print("Q1  allocation matrix A (plus frame, defaults), rows u_T, τx, τy, τz; columns rotors 1..8:")
    for row in A:
        print("    " + " ".join(f"{x: .3e}" for x in row))
    print(f"    rank {np.linalg.matrix_rank(A)} of 8 inputs; thrust margin: max {p.max_thrust:.1f} N, hover "
          f"{p.mass * GRAVITY:.2f} N, 8 m/s² + g needs {p.mass * math.hypot(8, GRAVITY):.2f} N")
    return {"A": A.tolist(), "rank": int(np.linalg.matrix_rank(A))}


def dynamics_checks() -> dict:
    """Torque-free tumbling (intermediate axis) and the RK4 order, as the tests check them."""
    from sitl.octocopter import rigidbody, so3

    J = (0.02, 0.03, 0.045)
    zero = (0.0, (0.0, 0.0, 0.0))

    def free(s, h, n):
        for _ in range(n):
            s = rigidbody.rk4_step(s, h, lambda k: zero, (0.0, 0.0, 0.0), 1.0, J, 0.0)
        return s

    s0 = rigidbody.initial_state(w=(0.1, 4.0, 0.2))
    s = free(s0, 1e-3, 10_000)
    L0, L = rigidbody.angular_momentum_world(s0, J), rigidbody.angular_momentum_world(s, J)
    E0, E = rigidbody.rotational_energy(s0, J), rigidbody.rotational_energy(s, J)
    R = so3.as_matrix(so3.quat_to_rot(s[6:10]))
    s1 = rigidbody.initial_state(w=(1.0, 2.0, 0.5))
    ref = np.array(free(s1, 1e-4, 10_000))
    e1, e2 = (np.abs(np.array(free(s1, h, int(round(1 / h)))) - ref).max() for h in (0.02, 0.01))
    res = {"momentum_drift": float(np.linalg.norm(L - L0) / np.linalg.norm(L0)), "energy_drift": float(abs(E - E0) / E0),
           "orthonormality": float(np.abs(R.T @ R - np.eye(3)).max()), "rk4_halving_ratio": float(e1 / e2)}
    print(f"DYN torque-free 10 s at 1 kHz: |ΔL|/|L| {res['momentum_drift']:.1e}, |ΔE|/E {res['energy_drift']:.1e}, "
          f"max|RᵀR − I| {res['orthonormality']:.1e}; RK4 error ratio when halving h: {res['rk4_halving_ratio']:.1f}")
    return res


def q5(out: Path) -> dict:
    r = sim.run(DEFAULTS, trajectories.climb_and_yaw(4.0, math.pi / 2, 20.0), 30.0, record_every=10)
    hold, whole = sim.summary(r, after=20.0), sim.summary(r)
    ep = r["p"] - r["p_d"]
    ev = r["v"] - r["v_d"]
    res = {"pos_err_max": whole["pos_err_max"], "att_err_max": whole["att_err_max"],
           "hold_pos_err_max": hold["pos_err_max"], "hold_att_err_max": hold["att_err_max"],
           "thrust_min": float(r["f"].min()), "thrust_max": float(r["f"].max()),
           "tau_z_max": float(np.abs(r["tau"][:, 2]).max()), "tau_xy_max": float(np.abs(r["tau"][:, :2]).max())}
    print(f"Q5  climb 4 m + yaw 90° in 20 s, 10 s hold (geometric): max |e_p| {res['pos_err_max'] * 1e3:.3f} mm, "
          f"max attitude error {res['att_err_max'] * 1e3:.3f} mrad; during the hold {res['hold_pos_err_max'] * 1e3:.2e} mm, "
          f"{res['hold_att_err_max'] * 1e3:.2e} mrad; thrust {res['thrust_min']:.3f}..{res['thrust_max']:.3f} N "
          f"(weight {DEFAULTS.mass * GRAVITY:.3f}); max |τz| {res['tau_z_max'] * 1e3:.3f} mN·m")
    plt = _plt()
    t = r["t"]
    panels = [("position error e_p [mm]", ep * 1e3, ("x", "y", "z")),
              ("velocity error ė_p [mm/s]", ev * 1e3, ("x", "y", "z")),
              ("attitude error e_R [mrad]", r["e_R"] * 1e3, ("x", "y", "z")),
              ("rate error e_Ω [mrad/s]", r["e_W"] * 1e3, ("x", "y", "z")),
              ("thrust u_T [N]", r["f"][:, None], ("u_T",)),
              ("torque τ [mN·m]", r["tau"] * 1e3, ("x", "y", "z"))]
    fig, axes = plt.subplots(3, 2, figsize=(11, 9), sharex=True)
    for ax, (title, y, labels) in zip(axes.ravel(), panels):
        for k, lab in enumerate(labels):
            ax.plot(t, y[:, k], label=lab, lw=1)
        ax.set_title(title, fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle("Q5: geometric control, climb 4 m while yawing 90° (20 s), then hold (world NED, body FRD)")
    fig.tight_layout()
    fig.savefig(out / "q5_tracking.png", dpi=110)
    plt.close(fig)
    return res


def q2(out: Path, quick: bool) -> dict:
    cases = {
        "climb_and_yaw": ("track", trajectories.climb_and_yaw(4.0, math.pi / 2, 20.0), 30.0 if not quick else 8.0),
        "circle_r2_w1.2": ("track", trajectories.circle(2.0, 1.2), 10.0),
        "tilt_60deg_accel": ("accel", trajectories.tilt_manoeuvre(math.radians(60)), 4.0),
    }
    for deg in (60, 85, 89, 89.9, 120):
        cases[f"pitch_sweep_{deg}deg"] = ("attitude", trajectories.pitch_sweep(math.radians(deg)), 3.5)
    for deg in (60, 85, 89):
        cases[f"pitch_sweep_{deg}deg+gyro"] = ("attitude", trajectories.pitch_sweep(math.radians(deg)), 3.5)
    table, records = {}, {}
    print("Q2  comparison (same reference, same gains ω = 14/14/5 rad/s, ζ = 0.8):")
    print(f"    {'case':22s} {'law':13s} {'max|e_p| mm':>11s} {'max e_R mrad':>12s} {'rms e_R':>9s} "
          f"{'max|τ_cmd| N·m':>15s} {'rms|τ_cmd|':>11s}")
    for name, (mode, ref, T) in cases.items():
        for law in LAWS:
            noisy = name.endswith("+gyro")
            kw = {"rng": rng.stream(1, "report.gyro"), "gyro_noise": GYRO_NOISE} if noisy else {}
            with np.errstate(all="ignore"):
                r = sim.run(DEFAULTS, ref, T, mode=mode, controller=law, record_every=1 if mode == "attitude" else 10, **kw)
            s = sim.summary(r, after=3.0 if name.startswith("circle") else 0.0)
            table[f"{name}/{law}"] = s
            records[(name, law)] = r
            pe = f"{s['pos_err_max'] * 1e3:11.3f}" if mode == "track" else f"{'—':>11s}"
            print(f"    {name:22s} {law:13s} {pe} {s['att_err_max'] * 1e3:12.3f} {s['att_err_rms'] * 1e3:9.3f} "
                  f"{s['tau_max']:15.4g} {s['tau_rms']:11.4g}")
    print(f"    +gyro: white gyro noise σ = {GYRO_NOISE} rad/s per 1 kHz sample on the controller's body rate (seeded)")
    plt = _plt()
    panels = [("pitch_sweep_85deg", "pitch sweep to 85° (roll 10°)"),
              ("pitch_sweep_89.9deg", "pitch sweep to 89.9°"),
              ("pitch_sweep_120deg", "pitch sweep to 120° (through 90°)"),
              ("pitch_sweep_89deg+gyro", f"to 89°, gyro noise {GYRO_NOISE} rad/s")]
    fig, axes = plt.subplots(2, 4, figsize=(16, 6.5), sharex=True)
    for col, (key, title) in enumerate(panels):
        for law in LAWS:
            r = records[(key, law)]
            axes[0, col].semilogy(r["t"], np.maximum(np.degrees(r["att_err"]), 1e-3), label=law, lw=1)
            axes[1, col].semilogy(r["t"], np.maximum(np.linalg.norm(r["tau"], axis=1), 1e-4), label=law, lw=1)
        axes[0, col].set_title(title, fontsize=10)
        axes[0, col].set_ylabel("attitude error [deg]")
        axes[1, col].set_ylabel("|τ commanded| [N·m]")
        axes[1, col].set_xlabel("t [s]")
        for ax in axes[:, col]:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.suptitle("Q2: attitude laws near and through pitch ±90° (RPY singularity)")
    fig.tight_layout()
    fig.savefig(out / "q2_singularity.png", dpi=110)
    plt.close(fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.8))
    for law in LAWS:
        r = records[("circle_r2_w1.2", law)]
        axes[0].plot(r["t"], np.linalg.norm(r["p"] - r["p_d"], axis=1) * 1e3, label=law, lw=1)
        r = records[("tilt_60deg_accel", law)]
        axes[1].plot(r["t"], np.degrees(r["att_err"]), label=law, lw=1)
    axes[0].set_title("circle r = 2 m, ω = 1.2 rad/s: |e_p| [mm]", fontsize=10)
    axes[1].set_title("acceleration setpoint tilting the thrust 60°: attitude error [deg]", fontsize=10)
    for ax in axes:
        ax.set_xlabel("t [s]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "q2_tracking.png", dpi=110)
    plt.close(fig)
    return table


def _settling(t, y, target, tol):
    bad = np.abs(y - target) > tol
    return float(t[np.nonzero(bad)[0][-1]]) if bad.any() else 0.0


def q4(out: Path, quick: bool) -> dict:
    target = np.array([*demo.FORCE[:2], -(demo.NOMINAL_MASS - demo.TRUE_MASS) * GRAVITY, *demo.TORQUE])
    runs = [(1, c0) for c0 in (1.0, 10.0, 50.0, 100.0)] + [(r, 10.0) for r in (2, 3, 5, 10, 30)]
    if not quick:
        runs += [(100, 10.0), (120, 10.0)]
    noise = (0.01, 0.001)  # velocity m/s, gyro rad/s: for the smoothing column only
    print("Q4  wrench observer, the problem's experiment (true wrench f = (0.5, 0.5, -2.4525) N, τz = 0.2 N·m):")
    print(f"    {'r':>4s} {'c0':>6s} {'t_2% fx':>8s} {'t_2% τz':>8s} {'peak fx/0.5':>11s} {'f̂ at 10 s':>26s} "
          f"{'τ̂z':>7s} {'m̂ kg':>7s} {'σ(f̂x) noisy':>12s}")
    table, series = {}, {}
    for r, c0 in runs:
        with np.errstate(all="ignore"):
            try:
                e = demo.experiment(r, c0, record_every=10)
            except Exception as exc:  # the diverged cases are part of the answer
                print(f"    {r:4d} {c0:6g}  diverged: {exc}")
                table[f"r{r}_c0{c0:g}"] = {"diverged": True}
                continue
            en = demo.experiment(r, c0, record_every=1, sensor_noise=noise, seed=1) if r <= 30 else None
        s = e["series"]
        t = s[:, 0]
        row = {"t2_fx": _settling(t, s[:, 1], target[0], 0.02 * 0.5), "t2_tz": _settling(t, s[:, 6], 0.2, 0.02 * 0.2),
               "peak_fx_ratio": float(np.max(s[:, 1]) / 0.5), "force": e["force"], "torque_z": e["torque"][2],
               "mass": e["mass"]}
        if en is not None:
            sn = en["series"]
            row["noise_std_fx"] = float(np.std(sn[sn[:, 0] > 8.0, 1]))
        table[f"r{r}_c0{c0:g}"] = row
        series[(r, c0)] = s
        f = e["force"]
        ns = f"{row['noise_std_fx']:12.4f}" if "noise_std_fx" in row else f"{'—':>12s}"
        print(f"    {r:4d} {c0:6g} {row['t2_fx']:8.3f} {row['t2_tz']:8.3f} {row['peak_fx_ratio']:11.3f} "
              f"({f[0]:.4f}, {f[1]:.4f}, {f[2]:.4f}) {e['torque'][2]:7.4f} {e['mass']:7.4f} {ns}")
    e5 = demo.experiment(1, 10.0, duration=5.0)
    print(f"    r = 1, c0 = 10 after 5 s: force ({e5['force'][0]:.6f}, {e5['force'][1]:.6f}, {e5['force'][2]:.6f}) N, "
          f"τz {e5['torque'][2]:.6f} N·m, mass {e5['mass']:.6f} kg")
    table["r1_c010_at_5s"] = e5
    print(f"    noisy column: velocity σ = {noise[0]} m/s, gyro σ = {noise[1]} rad/s at 1 kHz, std of f̂x over 8–10 s")
    plt = _plt()
    for fname, keys, title in (("q4_c0.png", [(1, c) for c in (1.0, 10.0, 50.0, 100.0)], "r = 1, c0 varied"),
                               ("q4_order.png", [(r, 10.0) for r in (1, 3, 10, 30)], "c0 = 10, r varied")):
        fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
        names = ("f̂x [N]", "f̂y [N]", "f̂z [N]", "τ̂x [N·m]", "τ̂y [N·m]", "τ̂z [N·m]")
        for k, ax in enumerate(axes.ravel()):
            for key in keys:
                if key in series:
                    s = series[key]
                    ax.plot(s[:, 0], s[:, 1 + k], lw=1, label=f"r={key[0]}, c0={key[1]:g}")
            ax.axhline(target[k], color="k", ls=":", lw=0.8)
            ax.set_title(names[k], fontsize=10)
            ax.grid(alpha=0.3)
        axes[0, 0].legend(fontsize=8)
        for ax in axes[-1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"Q4: momentum-based wrench observer, {title} (world NED; dotted: truth)")
        fig.tight_layout()
        fig.savefig(out / fname, dpi=110)
        plt.close(fig)
    return table


def q3(out: Path) -> dict:
    R = DEFAULTS.rotor_radius
    zr = np.linspace(0.26, 4.0, 400)
    raw = 1 / (1 - (1 / (4 * zr)) ** 2)
    clipped = [aero.ground_effect_ratio(z * R, R, DEFAULTS.ground_clip) for z in zr]
    ceil = [aero.ceiling_effect_ratio(z * R, R, k1, k2, DEFAULTS.ground_clip) for z in zr for k1, k2 in [(16.0, 0.0)]]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6.5, 4))
    ax.plot(zr, raw, "k:", label="Cheeseman–Bennett 1/(1 − (R/4z)²)")
    ax.plot(zr, clipped, lw=2, label=f"used: held below z/R = {DEFAULTS.ground_clip}")
    ax.plot(zr, [aero.ceiling_effect_ratio(z * R, R, 8.0, 0.05) for z in zr], lw=1,
            label="ceiling, k1 = 8, k2 = 0.05 m")
    ax.set_ylim(0.95, 2.0)
    ax.set_xlabel("z / R")
    ax.set_ylabel("T_IGE / T_OGE")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "q3_ground_effect.png", dpi=110)
    plt.close(fig)
    pts = {f"{z}": aero.ground_effect_ratio(z * R, R, DEFAULTS.ground_clip) for z in (0.5, 1.0, 2.0, 4.0)}
    print("Q3  ground-effect ratio at z/R = " + ", ".join(f"{k}: {v:.4f}" for k, v in pts.items())
          + f"; clip value {aero.ground_effect_ratio(0, R, DEFAULTS.ground_clip):.4f}; "
          f"ceiling (k1 = 16, k2 = 0) equals it: {bool(np.allclose(ceil, clipped))}")
    return pts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/octocopter")
    ap.add_argument("--quick", action="store_true", help="shorter runs (a smoke test of this script)")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    res = {"q1": q1_allocation(), "dynamics": dynamics_checks(), "q3": q3(out), "q5": q5(out), "q2": q2(out, a.quick), "q4": q4(out, a.quick)}
    (out / "results.json").write_text(json.dumps(res, indent=1, default=float))
    print(f"figures and results.json in {out}/")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
