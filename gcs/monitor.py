"""`roost monitor`: the ground station's live view of a running scenario, from Zenoh only.

It subscribes to ``roost/<run>/**`` and shows what it has, so it can attach at any moment (before
the start, mid-run, after any process restarts) and never competes with a ground station for the
MAVLink port. :class:`gcs.monitor_state.MonitorState` folds the samples into a view model; here
:func:`status_line` / :func:`screen` render it and :func:`cmd_monitor` is the shell (session,
queue, refresh loop).

On a terminal it redraws a full screen (plain ANSI) four times a second; otherwise, or with
``--plain``, it prints one ``key=value`` status line per second and one line per event.
"""

from __future__ import annotations

import math
import queue
import signal
import sys
import time

from gcs.monitor_state import STALE_AFTER, MonitorState, Vehicle, View
from roost.errors import InputError

SCREEN_PERIOD, LINE_PERIOD = 0.25, 1.0


# --- renderers -------------------------------------------------------------------------------------


def _f(v, fmt: str = ".1f") -> str:
    return "-" if v is None else format(v, fmt)


def _xyz(v) -> str:
    return "-" if v is None else ",".join(f"{c:.1f}" for c in v)


def event_line(run: str, ev: tuple) -> str:
    t, source, name, text = ev
    return f"event run={run} t={_f(t, '.2f')} source={source} name={name} text={text}"


def rejected_total(view: View) -> int:
    return sum(sum(k.values()) for k in view.rejected.values())


def status_line(view: View) -> str:
    """One ``key=value`` line (values never contain spaces; '-' is unknown)."""
    e = view.estimate
    parts = [f"t={_f(view.t, '.2f')}", f"run={view.run or '-'}", f"phase={view.phase or '-'}",
             f"drone={_xyz(view.drone.position)}", f"drone_speed={_f(view.drone.speed, '.2f')}",
             f"nav={_xyz(view.nav.position)}", f"nav_sigma={_f(view.nav_sigma, '.2f')}",
             f"nav_err={_f(view.nav_error, '.2f')}",
             f"aircraft={_xyz(view.aircraft.position)}", f"aircraft_speed={_f(view.aircraft.speed, '.2f')}",
             f"comms={view.comms}", f"battery={_f(view.battery, '.0f')}"]
    if e is not None:
        s = e.sigma or (None,) * 6
        parts += [f"est_n={e.samples if e.samples is not None else '-'}",
                  f"rho={_f(e.q[5])}±{_f(s[5])}", f"v={_f(e.q[4], '.2f')}±{_f(s[4], '.2f')}",
                  f"res_xy={_f(None if e.residual_rms is None else math.hypot(*e.residual_rms[:2]) / math.sqrt(2), '.2f')}"]
    parts += [f"d_pad={_f(view.distance_to_pad, '.2f')}", f"miss_sigma={_f(view.predicted_miss_sigma, '.2f')}",
              f"pad_err={_f(view.pad_error, '.2f')}", f"rejected={rejected_total(view)}"]
    ts = view.target_sensor
    if ts is not None:
        parts += [f"target_frames={ts.frames}", f"target_outliers={ts.outliers}",
                  f"target_taken={ts.accepted if ts.accepted is not None else '-'}",
                  f"target_refused={sum(ts.refused.values())}"]
    if view.precision is not None:
        parts += [f"precision={view.precision}", f"rel_sigma={_f(view.rel_sigma, '.2f')}",
                  f"target_fixes={view.target_fixes if view.target_fixes is not None else '-'}",
                  f"target_rejected={view.target_rejected if view.target_rejected is not None else '-'}"]
    if view.verdict:
        parts.append(f"verdict={view.verdict.get('outcome') or '-'}")
    if view.stale:
        parts.append("stale=" + ",".join(view.stale))
    return " ".join(parts)


def screen(view: View, endpoint: str = "") -> str:
    """The full-screen text (no escape codes; the shell adds them)."""
    if view.run is None:
        return f"Roost monitor: waiting for a run on {endpoint or 'Zenoh'} ..."
    e = view.estimate
    head = f"Roost monitor  run {view.run}   sim t = {_f(view.t, '.2f')} s   phase {(view.phase or '-').upper()}"
    if len(view.runs) > 1:
        head += f"   (runs seen: {', '.join(view.runs)})"
    rows = [head, "",
            f"{'':18}{'x north':>10}{'y east':>10}{'z up':>10}{'speed':>9}",
            _vehicle_row("aircraft (truth)", view.aircraft)
            + (f"   heading {math.degrees(view.aircraft_psi) % 360:5.1f}°" if view.aircraft_psi is not None else ""),
            _vehicle_row("drone (truth)", view.drone)
            + (f"   battery {view.battery:.0f}%" if view.battery is not None else "")
            + ("   FAILSAFE" if view.failsafe else ""),
            _vehicle_row("drone (estimate)", view.nav)
            + f"   σ_pos {_f(view.nav_sigma, '.2f')} m   error {_f(view.nav_error, '.2f')} m", ""]
    last = f"last broadcast t={_f(view.t_last_aircraft)} s" if view.t_last_aircraft is not None else ""
    if view.t_comms_lost is not None:
        rows.append(f"comms      LOST, detected at t={view.t_comms_lost:.1f} s   {last}")
    elif view.t_last_aircraft is not None and view.t is not None:
        rows.append(f"comms      receiving: {view.t - view.t_last_aircraft:.1f} s since the last broadcast")
    else:
        rows.append("comms      -")
    if e is None:
        rows.append("estimate   none yet")
    else:
        s = e.sigma or (None,) * 6
        names = ("x0", "y0", "z0", "ψ0", "v", "ρ")
        fmts = (".1f", ".1f", ".1f", ".4f", ".3f", ".1f")
        rows.append(f"estimate   from {e.samples if e.samples is not None else '?'} samples, "
                    f"{e.iterations if e.iterations is not None else '?'} iterations"
                    + ("" if e.converged in (None, True) else ", NOT CONVERGED"))
        rows.append("           " + "   ".join(f"{n} {_f(q, fm)}±{_f(sd, fm)}" for n, q, sd, fm in zip(names, e.q, s, fmts)))
        if e.residual_rms is not None:
            r = e.residual_rms
            rows.append(f"           residual RMS  x {r[0]:.2f} m  y {r[1]:.2f} m  z {r[2]:.2f} m  ψ {r[3]:.4f} rad")
    rows.append(f"landing    distance to predicted pad {_f(view.distance_to_pad, '.2f')} m   "
                f"predicted miss σ {_f(view.predicted_miss_sigma, '.2f')} m   touchdown t={_f(view.touchdown_time)} s   "
                f"pad prediction error {_f(view.pad_error, '.2f')} m")
    ts = view.target_sensor
    if ts is not None:
        rows.append(f"target     {ts.frames} LANDING_TARGET frames sent ({ts.outliers} false), "
                    f"{ts.accepted if ts.accepted is not None else '?'} taken by the guidance, "
                    f"{sum(ts.refused.values())} refused"
                    + (f" ({', '.join(f'{k} {n}' for k, n in sorted(ts.refused.items()))})" if ts.refused else "")
                    + (f"   last measured t={ts.t_measured:.2f} s, {ts.age * 1000:.0f} ms before it arrived"
                       if ts.t_measured is not None and ts.age is not None else ""))
    if view.precision is not None:
        rows.append(f"precision  {view.precision.upper()}   relative σ {_f(view.rel_sigma, '.2f')} m   "
                    f"fixes {view.target_fixes if view.target_fixes is not None else '-'}, gated out "
                    f"{view.target_rejected if view.target_rejected is not None else '-'}")
    if view.rejected:
        rows.append("rejected   " + "   ".join(
            f"{proc} {sum(k.values())}" + (f" ({', '.join(f'{kk} {n}' for kk, n in sorted(k.items()))})" if k else "")
            for proc, k in sorted(view.rejected.items())))
    else:
        rows.append("rejected   (counters not published yet)")
    if view.verdict:
        v = view.verdict
        rows.append(f"verdict    {(v.get('outcome') or '-').upper()} at t={_f(v.get('t'))} s   miss "
                    f"{_f(v.get('miss_distance'), '.2f')} m   relative speed {_f(v.get('relative_speed'), '.2f')} m/s")
    if view.stale:
        rows.append("stale      no sample for > {:.0f} s: {}".format(STALE_AFTER, ", ".join(view.stale)))
    rows += ["", "events"] + [f"  t={_f(t, '7.2f')}  {src:9} {name:15} {text}" for t, src, name, text in view.events]
    return "\n".join(rows)


def _vehicle_row(label: str, v: Vehicle) -> str:
    p = v.position or (None, None, None)
    return f"{label:18}" + "".join(f"{_f(c):>10}" for c in p) + f"{_f(v.speed, '.2f'):>9}"


# --- the shell ---------------------------------------------------------------------------------------


def _open(endpoint: str, deadline: float):
    """A client session, retrying until the router is up (the monitor may start first); a malformed
    endpoint is an InputError at once."""
    from roost.bus import open_client
    told = False
    while True:
        try:
            return open_client(endpoint)
        except Exception as exc:   # zenoh's own error type
            text = str(exc)
            if "Unable to connect" not in text:
                raise InputError(f"--zenoh {endpoint}: {text.split(' at /')[0][:200]}") from None
            if time.monotonic() >= deadline:
                return None
            if not told:
                print(f"roost monitor: waiting for the Zenoh router at {endpoint} ...", file=sys.stderr, flush=True)
                told = True
            time.sleep(0.5)


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def cmd_monitor(args) -> int:
    duration = args.duration
    if duration is not None and not (duration > 0 and math.isfinite(duration)):
        raise InputError(f"--duration: must be > 0 seconds, got {duration}")
    if not args.run or "/" in args.run:
        raise InputError(f"--run: must be a run name or '*', got {args.run!r}")
    from roost.proc import start_lifeline, wait_to_start
    start_lifeline(getattr(args, "lifeline", None))
    wait_to_start()   # under docker-compose: until the recorder has written the run's logins
    signal.signal(signal.SIGTERM, _terminate)     # so the finally below restores the terminal
    out = sys.stdout
    tty = out.isatty() and not args.plain
    start = time.monotonic()
    end = start + duration if duration is not None else math.inf
    samples: queue.SimpleQueue = queue.SimpleQueue()
    state = MonitorState()
    session = _open(args.zenoh, end)
    if session is None:
        print(f"roost monitor: no Zenoh router at {args.zenoh} within {duration} s", file=sys.stderr)
        return 1

    def on_sample(sample) -> None:
        from roost.bus import objects
        name, wall = str(sample.key_expr), time.time()
        for _text, obj in objects(sample.payload.to_bytes()):   # one, or a batch's
            samples.put((name, obj, wall))

    sub = session.declare_subscriber(f"roost/{args.run}/**", on_sample)
    period = SCREEN_PERIOD if tty else LINE_PERIOD
    if tty:
        out.write("\x1b[?25l")
    # The first status line after one period: by then a live run has filled in every field.
    next_draw = time.monotonic() + (0.0 if tty else period)
    try:
        while True:
            now = time.monotonic()
            if now >= end:
                break
            try:
                key, obj, wall = samples.get(timeout=max(0.0, min(next_draw, end) - now))
                for run, ev in state.update(key, obj, wall):
                    if not tty:
                        out.write(event_line(run, ev) + "\n")
                        out.flush()
                continue_draw = time.monotonic() >= next_draw
            except queue.Empty:
                continue_draw = True
            if continue_draw and time.monotonic() < end:
                view = state.view(time.time())
                if tty:
                    out.write("\x1b[H\x1b[2J" + screen(view, args.zenoh) + "\n")
                else:
                    # the wall time lets a log reader line the status up with other records
                    out.write(f"wall={time.time():.3f} " + status_line(view) + "\n")
                out.flush()
                next_draw += period
                if next_draw < time.monotonic():
                    next_draw = time.monotonic() + period
    finally:
        if tty:
            out.write("\x1b[?25h")
            out.flush()
        try:
            sub.undeclare()
            session.close()
        except Exception:
            pass
    return 0
