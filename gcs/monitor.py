"""`roost monitor`: the ground station's live view of a running scenario, from Zenoh only.

It subscribes to ``roost/<run>/**`` and shows what it has, so it can attach at any moment (before
the start, mid-run, after any process restarts) and never competes with a ground station for the
MAVLink port. Three layers:

- :class:`MonitorState` folds (key, payload, wall time) into a view model; pure and testable without
  Zenoh; hostile or partial payloads leave the fields they would have filled unknown;
- :func:`status_line` / :func:`screen` render a :class:`View` as text;
- :func:`cmd_monitor` is the shell: session, queue, refresh loop.

On a terminal it redraws a full screen (plain ANSI) four times a second; otherwise, or with
``--plain``, it prints one ``key=value`` status line per second and one line per event.
"""

from __future__ import annotations

import math
import queue
import signal
import sys
import time
from dataclasses import dataclass, field

from gcs.recorder import split_key
from roost import circle
from roost.errors import InputError

STALE_AFTER = 2.0        # wall s without a sample before a source is shown as stale
RESTART_JUMP = 1.0       # sim s the clock must go back by to count as a restart of the drone SITL
EVENTS_KEPT = 8
SCREEN_PERIOD, LINE_PERIOD = 0.25, 1.0


# --- payload readers: anything malformed is None ---------------------------------------------------------


def _num(p: dict, k: str) -> float | None:
    v = p.get(k)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return None
    return float(v)


def _vec(p: dict, k: str, n: int = 3) -> tuple[float, ...] | None:
    v = p.get(k)
    if not isinstance(v, (list, tuple)) or len(v) != n:
        return None
    out = []
    for x in v:
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            return None
        out.append(float(x))
    return tuple(out)


def _norm(v) -> float | None:
    return None if v is None else math.sqrt(sum(x * x for x in v))


def _text(p: dict, k: str, limit: int = 200) -> str | None:
    v = p.get(k)
    return None if not isinstance(v, str) else v[:limit].replace("\n", " ").replace("\x1b", "")


# --- the view model ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Vehicle:
    t: float | None = None
    position: tuple | None = None
    velocity: tuple | None = None

    @property
    def speed(self) -> float | None:
        return _norm(self.velocity)

    def at(self, t: float) -> tuple | None:
        """Position extrapolated to sim time t along its velocity (samples come at 10-50 Hz)."""
        if self.position is None or self.t is None:
            return None
        if self.velocity is None:
            return self.position
        return tuple(p + v * (t - self.t) for p, v in zip(self.position, self.velocity))


@dataclass(frozen=True)
class Estimate:
    t: float | None
    q: tuple                 # (x0, y0, z0, psi0, v, rho)
    sigma: tuple | None      # √diag(cov)
    residual_rms: tuple | None
    samples: int | None
    iterations: int | None
    converged: bool | None


@dataclass(frozen=True)
class View:
    run: str | None = None
    t: float | None = None
    phase: str | None = None
    aircraft: Vehicle = Vehicle()
    aircraft_psi: float | None = None
    drone: Vehicle = Vehicle()
    battery: float | None = None
    failsafe: bool | None = None
    nav: Vehicle = Vehicle()
    nav_sigma: float | None = None
    nav_error: float | None = None           # |r̂ − r| against the truth at the estimate's time
    t_last_aircraft: float | None = None     # last broadcast the guidance service heard
    t_comms_lost: float | None = None
    estimate: Estimate | None = None
    distance_to_pad: float | None = None
    predicted_miss_sigma: float | None = None
    touchdown_time: float | None = None
    pad_error: float | None = None           # horizontal, predicted pad − true aircraft position
    rejected: dict = field(default_factory=dict)   # process → {kind: n}
    verdict: dict | None = None
    events: tuple = ()                       # (t, source, name, text), newest last
    stale: tuple = ()                        # sources without a sample for STALE_AFTER wall s
    restarts: int = 0
    runs: tuple = ()                         # every run name seen

    @property
    def comms(self) -> str:
        if self.t_comms_lost is not None:
            return f"lost@{self.t_comms_lost:.1f}"
        if self.t_last_aircraft is not None and self.t is not None:
            return f"ok:{max(0.0, self.t - self.t_last_aircraft):.1f}s"
        return "-"


SOURCES = ("clock", "truth/aircraft", "truth/drone", "guidance/nav", "guidance/plan")


class _Run:
    """What is known of one run; replaced wholesale (but for its events) when its clock restarts."""

    def __init__(self, name: str, events: list | None = None, restarts: int = 0):
        self.name = name
        self.t: float | None = None          # latest sim time of any source
        self.t_clock: float | None = None    # latest of the clock alone
        self.fields: dict = {}
        self.seen: dict[str, float] = {}     # source → wall time of its last sample
        self.rejected: dict[str, dict] = {}
        self.events: list = events if events is not None else []
        self.restarts = restarts
        self.last_wall = -math.inf


class MonitorState:
    def __init__(self):
        self._runs: dict[str, _Run] = {}

    def update(self, key: str, payload: dict, wall: float) -> list[str]:
        """Fold one sample in; returns the event lines it produces (for the plain-text output)."""
        parts = split_key(key)
        if parts is None or not isinstance(payload, dict):
            return []
        name, source = parts
        run = self._runs.get(name)
        if run is None:
            run = self._runs[name] = _Run(name)
        t = _num(payload, "t")
        lines: list[str] = []
        # Only the clock against itself: Zenoh may deliver another process's samples ahead of a
        # batch of clock samples, but one publisher's samples arrive in order.
        if source == "clock" and t is not None and run.t_clock is not None and t < run.t_clock - RESTART_JUMP:
            note = (t, "monitor", "restart", f"sim clock went back from {run.t_clock:.1f} s to {t:.1f} s")
            run = self._runs[name] = _Run(name, run.events + [note], run.restarts + 1)
            lines.append(_event_line(name, note))
        if t is not None and (run.t is None or t > run.t):
            run.t = t
        if source == "clock" and t is not None:
            run.t_clock = t
        run.seen[source] = wall
        run.last_wall = max(run.last_wall, wall)
        f = run.fields
        if source == "truth/aircraft":
            f["aircraft"] = Vehicle(t, _vec(payload, "position"), _vec(payload, "velocity"))
            f["aircraft_psi"] = _num(payload, "psi")
        elif source == "truth/drone":
            f["drone"] = Vehicle(t, _vec(payload, "position"), _vec(payload, "velocity"))
            f["battery"] = _num(payload, "battery")
            fs = payload.get("failsafe")
            f["failsafe"] = fs if isinstance(fs, bool) else None
        elif source == "guidance/nav":
            x = _vec(payload, "x", 6)
            f["nav"] = Vehicle(t, x[:3], x[3:]) if x else Vehicle(t)
            f["nav_sigma"] = _num(payload, "position_sigma")
        elif source == "guidance/plan":
            phase = _text(payload, "phase", 20)
            f["phase"] = phase
            for k in ("distance_to_pad", "predicted_miss_sigma", "touchdown_time", "t_last_aircraft"):
                f[k] = _num(payload, k)
            if "t_comms_lost" in payload:
                f["t_comms_lost"] = _num(payload, "t_comms_lost")
            f["pad"] = (t, _vec(payload, "pad"))
        elif source == "guidance/estimate":
            f["estimate"] = _estimate(payload, t)
        elif source.startswith(("stats/", "counters/")):
            # counters/ during the run, stats/ (the final ones) at its end
            run.rejected[source.split("/", 1)[1]] = _rejected(payload)
        elif source == "events":
            ev = (t, _text(payload, "source", 20) or "?", _text(payload, "name", 40) or "?",
                  _text(payload, "text") or "")
            run.events.append(ev)
            del run.events[:-EVENTS_KEPT]
            lines.append(_event_line(name, ev))
            if ev[2] == "comms_loss" and f.get("t_comms_lost") is None:
                f["t_comms_lost"] = t
            elif ev[2] == "comms_restored":
                f["t_comms_lost"] = None
            elif ev[2] == "verdict":
                f["verdict"] = {"outcome": _text(payload, "outcome", 20), "t": t,
                                "miss_distance": _num(payload, "miss_distance"),
                                "relative_speed": _num(payload, "relative_speed")}
        return lines

    def view(self, wall: float) -> View:
        """The run heard from most recently, as of wall time ``wall``."""
        if not self._runs:
            return View()
        run = max(self._runs.values(), key=lambda r: r.last_wall)
        f = run.fields
        drone, nav = f.get("drone", Vehicle()), f.get("nav", Vehicle())
        nav_error = None
        if nav.position is not None and nav.t is not None:
            truth = drone.at(nav.t)
            if truth is not None:
                nav_error = _norm([a - b for a, b in zip(nav.position, truth)])
        pad_error = None
        t_pad, pad = f.get("pad", (None, None))
        aircraft = f.get("aircraft", Vehicle())
        if pad is not None and t_pad is not None:
            truth = aircraft.at(t_pad)
            if truth is not None:
                pad_error = math.hypot(pad[0] - truth[0], pad[1] - truth[1])
        # After the verdict the processes exit: silence is then the end of the run, not a fault.
        stale = () if f.get("verdict") else tuple(
            s for s in SOURCES if s in run.seen and wall - run.seen[s] > STALE_AFTER)
        return View(run=run.name, t=run.t, phase=f.get("phase"), aircraft=aircraft,
                    aircraft_psi=f.get("aircraft_psi"), drone=drone, battery=f.get("battery"),
                    failsafe=f.get("failsafe"), nav=nav, nav_sigma=f.get("nav_sigma"), nav_error=nav_error,
                    t_last_aircraft=f.get("t_last_aircraft"), t_comms_lost=f.get("t_comms_lost"),
                    estimate=f.get("estimate"), distance_to_pad=f.get("distance_to_pad"),
                    predicted_miss_sigma=f.get("predicted_miss_sigma"), touchdown_time=f.get("touchdown_time"),
                    pad_error=pad_error, rejected=dict(run.rejected), verdict=f.get("verdict"),
                    events=tuple(run.events), stale=stale, restarts=run.restarts,
                    runs=tuple(sorted(self._runs)))


def _estimate(p: dict, t: float | None) -> Estimate | None:
    q = p.get("q")
    if not isinstance(q, dict):
        return None
    values = _vec({"q": [q.get(k) for k in circle.PARAMS]}, "q", 6)
    if values is None:
        return None
    sigma = None
    cov = p.get("cov")
    if isinstance(cov, list) and len(cov) == 6 and all(isinstance(r, list) and len(r) == 6 for r in cov):
        diag = _vec({"d": [cov[i][i] for i in range(6)]}, "d", 6)
        if diag is not None and min(diag) >= 0:
            sigma = tuple(math.sqrt(d) for d in diag)
    n, it = p.get("samples"), p.get("iterations")
    conv = p.get("converged")
    return Estimate(t, values, sigma, _vec(p, "residual_rms", 4),
                    n if isinstance(n, int) else None, it if isinstance(it, int) else None,
                    conv if isinstance(conv, bool) else None)


def _rejected(p: dict) -> dict:
    """Rejections by kind summed over a process's links (payload: links → {rejected: {kind: n}})."""
    out: dict[str, int] = {}
    links = p.get("links")
    if isinstance(links, dict):
        for link in links.values():
            rej = link.get("rejected") if isinstance(link, dict) else None
            if isinstance(rej, dict):
                for kind, n in rej.items():
                    if isinstance(n, int) and not isinstance(n, bool):
                        out[str(kind)[:40]] = out.get(str(kind)[:40], 0) + n
    return out


# --- renderers -------------------------------------------------------------------------------------


def _f(v, fmt: str = ".1f") -> str:
    return "-" if v is None else format(v, fmt)


def _xyz(v) -> str:
    return "-" if v is None else ",".join(f"{c:.1f}" for c in v)


def _event_line(run: str, ev: tuple) -> str:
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
    from roost.proc import start_lifeline
    start_lifeline(getattr(args, "lifeline", None))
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
        from roost.bus import decode
        obj = decode(sample.payload.to_bytes())
        if obj is not None:
            samples.put((str(sample.key_expr), obj, time.time()))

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
                for line in state.update(key, obj, wall):
                    if not tty:
                        out.write(line + "\n")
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
