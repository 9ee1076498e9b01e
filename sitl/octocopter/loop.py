"""The 1 kHz onboard loop, compiled by numba: filter → controller → allocation → motors → rigid body
→ wrench observer, for any number of inner periods per call.

The maths is the modules' own (:mod:`.so3`, :mod:`.controllers`, :mod:`.allocation`, :mod:`.rotors`,
:mod:`.aero`, :mod:`.rigidbody`, :mod:`.wrench`): their functions are ``register_jitable``, plain
Python when called from Python, inlined here when compiled. This module only composes them over the
state arrays that :class:`~sitl.octocopter.vehicle.Octocopter` owns; there is no second copy.

Compiled code is cached on disk (``cache=True``, in ``__pycache__`` next to this file, or numba's
user-wide cache when that is read-only), so only the first process after a change pays the compile
(:func:`compile_seconds` measures it, bench/bench_octocopter.py prints it; docs/performance.md).
numba keys its cache on this file alone; :data:`SOURCE_DIGEST`, a hash of every module the loop
inlines, is baked into the kernels as a closure constant, so editing any of them recompiles too.

Layouts (float64 arrays unless said):

* ``veh``: c_T, m, Jx, Jy, Jz, C_d, Ts, ω_min, ω_max, rotor radius, ground clip, motor decay at
  θ = 0, ½, 1, ω_min², ω_max², gyro σ, velocity σ, rate σ, feed-forward (0/1) — indices ``V_*``.
* ``rot`` (3 × 8): τx per newton, τy per newton, τz per ω² of each rotor; ``hubs`` (8 × 3);
  ``cols`` (4 × 8) from :meth:`.allocation.Allocator.columns`.
* ``ctl``: nominal mass, C_d, k_p (3), k_v (3); ``law`` 0 geometric, 1 hierarchical, 2 passivity,
  ``lawg`` (4 × 3) its gains (J and the law's three gain vectors).
* ``mode`` 0: ``u`` = (a (3, NED), ψ) through the setpoint filter; 1: a, ψ, ȧ, ä, ψ̇, ψ̈ (filter
  bypassed); 2: position reference p, v, a, j, s (15), ψ, ψ̇, ψ̈; 3: R_d (9), Ω_d, Ω̇_d, thrust.
* ``noise`` (n × k): standard normals of each period, gyro (3) then observer (6) when enabled.
* ``out`` (16): the last period's f, τ (3), R_d (9), Ω_d (3).
"""

from __future__ import annotations

import hashlib
import inspect
import math
import time

import numba
import numpy as np
from numba.extending import register_jitable as jitable

from sitl.octocopter import aero, allocation, rigidbody, rotors, so3, wrench
from sitl.octocopter.controllers import geometric, hierarchical, outer, passivity, rpy, setpoint

(V_CT, V_M, V_JX, V_JY, V_JZ, V_CD, V_DT, V_WMIN, V_WMAX, V_RADIUS, V_CLIP, V_E0, V_E1, V_E2, V_LO, V_HI,
 V_GYRO, V_NV, V_NW, V_FF) = range(20)
N_VEH = 20
GEOMETRIC, HIERARCHICAL, PASSIVITY = 0, 1, 2

_INLINED = (so3, rpy, outer, geometric, hierarchical, passivity, setpoint, allocation, rotors, aero,
            rigidbody, wrench)
SOURCE_DIGEST = int(hashlib.sha256(b"".join(inspect.getsource(m).encode() for m in _INLINED)).hexdigest()[:15], 16)


@jitable
def t3(a, i):
    return (a[i], a[i + 1], a[i + 2])


@jitable
def rotor_wrench(veh, rot, omega):
    """(f, τ) the nominal thrust model gives for rotor speeds ω (no ground effect)."""
    ct = veh[V_CT]
    f = tx = ty = tz = 0.0
    for i in range(omega.size):
        sq = omega[i] * omega[i]
        T = ct * sq
        f += T
        tx += rot[0, i] * T
        ty += rot[1, i] * T
        tz += rot[2, i] * sq
    return f, (tx, ty, tz)


@jitable
def observe(veh, rot, s, omega, omodel, K, gamma, oq, oknown, e, reset):
    """Feed the observer what the onboard software measures: v, Ω (with noise ``e`` of 6 when
    enabled), R and the rotor speeds (ESC telemetry) through the nominal thrust model."""
    v, W = t3(s, 3), t3(s, 10)
    if e.size:
        nv, nw = veh[V_NV], veh[V_NW]
        v = (v[0] + nv * e[0], v[1] + nv * e[1], v[2] + nv * e[2])
        W = (W[0] + nw * e[3], W[1] + nw * e[4], W[2] + nw * e[5])
    R = so3.quat_to_rot((s[6], s[7], s[8], s[9]))
    f, tau = rotor_wrench(veh, rot, omega)
    if reset:
        wrench.start(omodel, gamma, oq, oknown, v, W, R, f, tau)
    else:
        wrench.update(omodel, K, gamma, oq, oknown, v, W, R, f, tau)


@jitable
def attitude_law(law, lawg, R, W, Rd, Wd, dWd, F):
    J, g1, g2, g3 = t3(lawg[0], 0), t3(lawg[1], 0), t3(lawg[2], 0), t3(lawg[3], 0)
    if law == GEOMETRIC:
        return geometric.thrust(F, R), geometric.torque(J, g1, g2, R, W, Rd, Wd, dWd)
    if law == HIERARCHICAL:
        return hierarchical.thrust(F, R), hierarchical.torque(J, g1, g2, R, W, Rd, Wd, dWd)
    return passivity.thrust(F, R), passivity.torque(J, g1, g2, g3, R, W, Rd, Wd, dWd)


def _kernels(digest):
    @numba.njit(cache=True)
    def run(n, mode, u, fext, text, surf, noise, veh, rot, hubs, cols, ctl, law, lawg, fcoef, fy, fdy,
            s, omega, omodel, K, gamma, oq, oknown, out):
        """``n`` inner periods in place; see the module docstring for the layouts. ``surf``: NED
        depth of the landing surface, NaN for none."""
        stamp = digest  # noqa: F841 — a closure constant, so numba's cache key follows the sources
        if n == 0:   # the vehicle's warm-up call: compiled (or loaded from the cache) before any flight
            return
        no = omega.size
        wsq, wc, w = np.empty(no), np.empty(no), np.empty(no)
        ge = np.ones(no)
        gyro = veh[V_GYRO] != 0.0
        g0 = 3 if gyro else 0
        fe = t3(fext, 0)
        zero = (0.0, 0.0, 0.0)
        for k in range(n):
            R = so3.quat_to_rot((s[6], s[7], s[8], s[9]))
            W = t3(s, 10)
            if gyro:  # the body rate as the controller's gyro reports it
                sg = veh[V_GYRO]
                W = (W[0] + sg * noise[k, 0], W[1] + sg * noise[k, 1], W[2] + sg * noise[k, 2])
            if mode == 3:
                Rd = (u[0], u[1], u[2], u[3], u[4], u[5], u[6], u[7], u[8])
                Wd = t3(u, 9)
                J, g1, g2, g3 = t3(lawg[0], 0), t3(lawg[1], 0), t3(lawg[2], 0), t3(lawg[3], 0)
                f = u[15]
                if law == GEOMETRIC:
                    tau = geometric.torque(J, g1, g2, R, W, Rd, Wd, t3(u, 12))
                elif law == HIERARCHICAL:
                    tau = hierarchical.torque(J, g1, g2, R, W, Rd, Wd, t3(u, 12))
                else:
                    tau = passivity.torque(J, g1, g2, g3, R, W, Rd, Wd, t3(u, 12))
            else:
                if mode == 2:
                    ref = (t3(u, 0), t3(u, 3), t3(u, 6), t3(u, 9), t3(u, 12))
                    F, dF, ddF = outer.thrust_position(ctl[0], ctl[1], t3(ctl, 2), t3(ctl, 5), t3(s, 0), t3(s, 3),
                                                       R, W, ref)
                    psi, dpsi, ddpsi = u[15], u[16], u[17]
                else:
                    if mode == 0:
                        dd = setpoint.advance(fcoef, fy, fdy, u[0], u[1], u[2], u[3])
                        a, da, dda = t3(fy, 0), t3(fdy, 0), (dd[0], dd[1], dd[2])
                        psi, dpsi, ddpsi = fy[3], fdy[3], dd[3]
                    else:
                        a, da, dda = t3(u, 0), t3(u, 4), t3(u, 7)
                        psi, dpsi, ddpsi = u[3], u[10], u[11]
                    fhat = t3(gamma[gamma.shape[0] - 1], 0) if veh[V_FF] != 0.0 else zero
                    F, dF, ddF = outer.thrust_accel(ctl[0], a, da, dda, fhat)
                Rd, Wd, dWd = outer.desired_attitude(F, dF, ddF, psi, dpsi, ddpsi)
                f, tau = attitude_law(law, lawg, R, W, Rd, Wd, dWd, F)
            # Allocation, motors, ground effect, rigid body.
            allocation.allocate(cols, veh[V_LO], veh[V_HI], f, tau[0], tau[1], tau[2], wsq)
            rotors.command_into(wsq, veh[V_WMIN], veh[V_WMAX], wc)
            if not math.isnan(surf):
                p = t3(s, 0)
                for i in range(no):
                    ge[i] = aero.ground_effect_ratio(aero.rotor_height(p, R, t3(hubs[i], 0), surf),
                                                     veh[V_RADIUS], veh[V_CLIP])
            tb = so3.tmul(R, t3(text, 0))
            ct = veh[V_CT]
            # Rotor speeds and the wrench they make at the RK4 stage times (θ = 0, ½, 1 of the step).
            fs = [0.0, 0.0, 0.0]
            ts = [zero, zero, zero]
            for j in range(3):
                rotors.speeds_into(omega, wc, veh[V_E0 + j], w)
                ft = tx = ty = tz = 0.0
                for i in range(no):
                    sq = w[i] * w[i]
                    T = ct * sq * ge[i]
                    ft += T
                    tx += rot[0, i] * T
                    ty += rot[1, i] * T
                    tz += rot[2, i] * sq
                fs[j] = ft
                ts[j] = (tx + tb[0], ty + tb[1], tz + tb[2])
            x = rigidbody.rk4((s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], s[8], s[9], s[10], s[11], s[12]),
                              veh[V_DT], fs[0], ts[0], fs[1], ts[1], fs[2], ts[2], fe, veh[V_M],
                              (veh[V_JX], veh[V_JY], veh[V_JZ]), veh[V_CD])
            for i in range(13):
                s[i] = x[i]
            for i in range(no):
                omega[i] = w[i]
            observe(veh, rot, s, omega, omodel, K, gamma, oq, oknown, noise[k, g0:], False)
        out[0] = f
        for i in range(3):
            out[1 + i] = tau[i]
            out[13 + i] = Wd[i]
        for i in range(9):
            out[4 + i] = Rd[i]

    @numba.njit(cache=True)
    def start_observer(veh, rot, s, omega, omodel, K, gamma, oq, oknown, e):
        stamp = digest  # noqa: F841 — as in the kernel above
        observe(veh, rot, s, omega, omodel, K, gamma, oq, oknown, e, True)

    return run, start_observer


run, start_observer = _kernels(SOURCE_DIGEST)


def compile_seconds(vehicle_factory) -> float:
    """Wall time of the first call in this process (compile, or load from the disk cache): the
    construction of the first vehicle from ``vehicle_factory()``, which warms the loop up, and one
    step of it."""
    t0 = time.perf_counter()
    v = vehicle_factory()
    v.reset([0.0, 0.0, 10.0], [0.0, 0.0, 0.0])
    v.step(np.zeros(3), 0.0, v.dt)
    return time.perf_counter() - t0
