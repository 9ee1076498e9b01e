"""Offline runs of the vehicle on a reference, recorded for figures, tests and comparisons.

The same :class:`~sitl.octocopter.vehicle.Octocopter` loop as the SITL, called through its NED
methods, so what is measured here is what flies.
"""

from __future__ import annotations

import numpy as np

from sitl.octocopter import so3
from sitl.octocopter.vehicle import Octocopter


def run(params, reference, duration: float, *, mode: str = "track", controller: str | None = None,
        drag: float = 0.0, record_every: int = 10, start=None, fext=(0.0, 0.0, 0.0), text=(0.0, 0.0, 0.0),
        **vehicle_kw) -> dict:
    """Fly ``reference`` (see :mod:`.trajectories`) for ``duration`` s; returns arrays of the record.

    ``mode`` "track": position reference, the vehicle starts on it; "accel": acceleration reference,
    analytic derivatives; "attitude": (R_d, Ω_d, Ω̇_d) at hover thrust; the last two start in hover at
    the origin. Keys: t, p, v, p_d, v_d, e_R
    (Lee's attitude error vector), e_W, att_err (geodesic angle, rad), f, tau (commanded), omega.
    """
    v = Octocopter(params, drag=drag, controller=controller, **vehicle_kw)
    v.reset([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    if mode == "track":
        (p0, v0, *_), (psi0, *_) = reference(0.0)
        v.s[0:3], v.s[3:6] = list(p0), list(v0)
        v.s[6:10] = list(so3.quat_from_yaw(psi0))
    rec = {k: [] for k in ("t", "p", "v", "p_d", "v_d", "e_R", "e_W", "att_err", "f", "tau", "omega", "euler")}
    n = int(round(duration / v.dt))
    for k in range(n):
        t = v.t
        if mode == "track":
            ref, yaw = reference(t)
            f, tau, Rd, Wd = v.step_track_ned(ref, yaw, fext, text)
            pd, vd = ref[0], ref[1]
        elif mode == "attitude":
            Rd_ref, Wd_ref, dWd_ref = reference(t)
            f, tau, Rd, Wd = v.step_attitude_ned(Rd_ref, Wd_ref, dWd_ref, params.mass * 9.81, fext, text)
            pd, vd = (np.nan,) * 3, (np.nan,) * 3
        else:
            a, da, dda, yaw = reference(t)
            f, tau, Rd, Wd = v.step_accel_ned(a, yaw[0], fext, text, derivatives=(da, dda, yaw[1], yaw[2]))
            pd, vd = (np.nan,) * 3, (np.nan,) * 3
        if (k + 1) % record_every and k + 1 != n:
            continue
        # The error of the state just reached against the reference it was steered towards.
        R, Rdm = so3.as_matrix(so3.quat_to_rot(v.s[6:10])), so3.as_matrix(Rd)
        W = np.array(v.s[10:13])
        rec["t"].append(v.t)
        rec["p"].append(v.s[0:3].tolist())
        rec["v"].append(v.s[3:6].tolist())
        rec["p_d"].append(pd)
        rec["v_d"].append(vd)
        rec["e_R"].append(0.5 * so3.vee(Rdm.T @ R - R.T @ Rdm))
        rec["e_W"].append(W - R.T @ Rdm @ np.array(Wd))
        rec["att_err"].append(so3.attitude_error(R, Rdm))
        rec["f"].append(f)
        rec["tau"].append(tau)
        rec["omega"].append(list(v.omega))
        rec["euler"].append(so3.euler_zyx(R))
    out = {k: np.array(x, dtype=float) for k, x in rec.items()}
    out["vehicle"] = v
    return out


def summary(r: dict, after: float = 0.0) -> dict:
    """Max/final errors and effort of a record, from time ``after`` on."""
    m = r["t"] >= after
    ep = np.linalg.norm(r["p"][m] - r["p_d"][m], axis=1)
    return {"pos_err_max": float(np.nanmax(ep)) if np.isfinite(ep).any() else float("nan"),
            "pos_err_final": float(ep[-1]),
            "att_err_max": float(np.max(r["att_err"][m])),
            "att_err_rms": float(np.sqrt(np.mean(r["att_err"][m] ** 2))),
            "att_err_final": float(r["att_err"][-1]),
            "tau_max": float(np.max(np.abs(r["tau"][m]))),
            "tau_rms": float(np.sqrt(np.mean(np.sum(r["tau"][m] ** 2, axis=1)))),
            "omega_sat_fraction": float(np.mean(np.any((r["omega"][m] >= r["vehicle"].params.omega_max - 1e-6)
                                                       | (r["omega"][m] <= r["vehicle"].params.omega_min + 1e-6),
                                                       axis=1)))}
