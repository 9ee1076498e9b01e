"""The guidance's reception of LANDING_TARGET: decoded reading → roost.target.RelativeFix, or a refusal.

The service (service.py) and the in-process loop (harness/closedloop.py) both pass every reading
through :meth:`TargetIntake.accept`, so they take and refuse the same frames. What wire decoding
already refuses (position_valid 0, another frame, NaN/inf, a non-unit q) and what the socket refuses
(unsigned, forged, wrong sender) never gets here; this adds the checks that need state:

- ``target_unexpected``: the scenario declares no relative sensor (no model, so no R to give it);
- ``target_stale``: a measurement time at or before the last accepted one, or more than the declared
  latency + STALE_MARGIN behind the clock;
- ``target_future``: a measurement time ahead of the clock.

Frames (docs/protocol.md):

- MAV_FRAME_BODY_FRD, as ArduPilot's AC_PrecLand reads it: the pad relative to the drone in the
  body frame at attitude q; r = flip_z(R(q) (x, y, z)).
- MAV_FRAME_LOCAL_NED, as PX4 reads it (``landing_target_pose.x_abs``): the pad's position in the
  local NED frame (origin: the scenario's origin). The relative fix is that minus the guidance's own
  navigation estimate at the measurement time, r̂ + v̂ (t − t_nav), and its covariance adds the
  estimate's P_rr to the sensor's.

The covariance is the declared model (roost.target) at the measured geometry: the camera's σ at the
measured height, with |ω| estimated from the attitude change since the previous accepted frame
(|ω| ≈ 2 acos |⟨q₀, q₁⟩| / Δt, when Δt ≤ OMEGA_WINDOW; else 0); the beacon's J diag(σ²) Jᵀ.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np

from roost import target, wire
from roost.scenario import TargetSensor

STALE_MARGIN = 0.5     # s beyond the declared latency: older measurements are refused
OMEGA_WINDOW = 0.2     # s: the longest gap between frames over which |ω| is estimated from q
FUTURE_SLACK = 1e-6    # s: the wire's µs rounding


class TargetIntake:
    """Checks and converts LANDING_TARGET readings against the declared sensor ``spec`` (None: none)."""

    def __init__(self, spec: TargetSensor | None):
        self.spec = spec
        self.t_last: float | None = None
        self._q_last: np.ndarray | None = None
        self.accepted = 0
        self.refused: Counter = Counter()

    def accept(self, t_now: float, reading, nav=None) -> target.RelativeFix:
        """The fix of ``reading`` (wire.landing_target_reading's tuple) arriving at ``t_now``, or
        wire.Reject. ``nav``: the guidance's own (r̂, v̂, P_rr, t_nav), mission frame, needed for LOCAL_NED."""
        try:
            fix = self._convert(t_now, reading, nav)
        except wire.Reject as r:
            self.refused[r.kind] += 1
            raise
        self.accepted += 1
        return fix

    def _convert(self, t_now: float, reading, nav) -> target.RelativeFix:
        t, frame, xyz, q, _kind = reading
        spec = self.spec
        if spec is None:
            raise wire.Reject("target_unexpected")
        if t > t_now + FUTURE_SLACK:
            raise wire.Reject("target_future", f"{t:.6f} > {t_now:.6f}")
        if (self.t_last is not None and t <= self.t_last) or t_now - t > spec.latency + STALE_MARGIN:
            raise wire.Reject("target_stale", f"{t:.6f}")
        if frame == wire.mavlink.MAV_FRAME_BODY_FRD:
            r = target.body_frd_to_mission(xyz, q)
            omega = self._omega(t, q)
            extra = None
        else:
            if nav is None:
                raise wire.Reject("target_no_nav")
            pos, vel, p_rr, t_nav = nav
            r = target.local_ned_to_mission(xyz) - (np.asarray(pos, float) + np.asarray(vel, float) * (t - t_nav))
            omega, extra = 0.0, np.asarray(p_rr, float)
        if spec.kind == target.CAMERA:
            cov = target.camera_cov(r[2], omega, spec.noise_scale)
        else:
            cov = target.beacon_cov(r, spec.range_std, spec.bearing_std)
        if extra is not None:
            cov = cov + extra
        self.t_last = t
        return target.RelativeFix(t=t, r=r, cov=cov, kind=spec.kind)

    def _omega(self, t: float, q) -> float:
        q = np.asarray(q, float) / np.linalg.norm(q)
        prev, t_prev = self._q_last, self.t_last
        self._q_last = q
        if prev is None or t_prev is None or not 0.0 < t - t_prev <= OMEGA_WINDOW:
            return 0.0
        return 2.0 * math.acos(min(1.0, abs(float(prev @ q)))) / (t - t_prev)


def core_nav(core) -> tuple:
    """(r̂, v̂, P_rr, t_nav) of a GuidanceCore's navigation filter, for LOCAL_NED frames."""
    return core.kf.x[:3].copy(), core.kf.x[3:6].copy(), core.kf.P[:3, :3].copy(), core.t_kf
