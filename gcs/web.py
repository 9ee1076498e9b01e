"""`roost web`: the ground station's page in a browser, read-only, on 127.0.0.1 (docs/web.md).

Live, it attaches to a run over Zenoh as `roost monitor` does (subscribe to ``roost/<run>/...``
but for the per-tick keys, fold with :class:`gcs.monitor_state.MonitorState`); it also serves the run and campaign directories named
on its command line, for replay. aiohttp serves the page, its one JavaScript file and JSON.

A slow browser cannot slow the run: Zenoh queues the samples in bounded rings (no Python runs per
sample); every 1/``--rate`` wall s the event loop folds the rings, serialises one snapshot and wakes
the clients. Each client's sender sends the newest snapshot when its previous send has drained, so
a slow client skips frames (counted) rather than queueing them. Every route is a GET: there is no
endpoint that changes anything.
"""

from __future__ import annotations

import asyncio
import json
import math
import sys
import threading
import time
from pathlib import Path

from roost.errors import InputError

STATIC = Path(__file__).with_name("web_static")
QUEUE_MAX = 200_000          # samples held per subscription between two folds (the oldest dropped beyond)
SEND_TIMEOUT = 10.0          # wall s a send may take before the client is dropped
SIM_STEP = 0.25              # sim s the run's clock advances before the next frame (a slow run: fewer frames)
FOLLOW = 1.0                 # sim s: the page keeps within this of the run while the wall rate allows
FAST_PERIOD = 1.0            # wall s between frames of a run too fast to follow within FOLLOW
ATTACH_WAIT = 10.0           # wall s the server waits for its Zenoh subscription before it listens
# What the page draws. Not the per-tick keys (clock, aircraft/ack: two thirds of the samples at
# 50 Hz of sim time), which would cost this process and the router most of its work for nothing.
WATCHED = ("truth/*", "guidance/*", "events", "counters/*", "stats/*")
# A viewer runs this much nicer than what started it (os.nice): on cores the lockstep fills, the
# scheduler gives the run's processes the CPU first and the viewer the gaps between their wake-ups.
VIEWER_NICE = 10
DEFAULT_ZENOH = "tcp/127.0.0.1:7447"
DEFAULT_PORT = 8765
PAGES = {"index.html": "text/html", "roost.js": "text/javascript", "roost.css": "text/css"}


class Pace:
    """When the next frame is due, at each fold (every 1/rate wall s). Frames follow sim time: none
    before the run's clock has advanced SIM_STEP (a run slower than real time, or paused, gets fewer).
    While frames at the rate keep the page within FOLLOW of sim time (up to rate × FOLLOW times real
    time: --speedup 2 at the default 2 frames/s), every fold that is due makes one. A faster run
    (--speedup max) cannot be followed that closely at a rate the browser can afford: it gets one frame
    per FAST_PERIOD wall s, its tracks growing, and at once a frame with each new event (the verdict)."""

    def __init__(self, rate: float):
        self.period = 1.0 / rate
        self.t = self.wall = None       # the sim and wall time of the latest frame
        self.events = 0                 # the events it showed

    def due(self, t: float | None, events: int, wall: float) -> bool:
        if self.t is None or t is None or events != self.events or t < self.t:
            return self._made(t, events, wall)
        dt, dw = t - self.t, wall - self.wall
        if dt < SIM_STEP:
            return False
        # 1.25: the folds' own jitter, and a lockstep running a little ahead of its --speedup
        fast = dt / max(dw, 1e-3) * self.period > 1.25 * FOLLOW
        return self._made(t, events, wall) if not fast or dw >= 0.95 * FAST_PERIOD else False

    def _made(self, t, events: int, wall: float) -> bool:
        self.t, self.events, self.wall = t, events, wall
        return True


class Feed:
    """Zenoh samples in (rings that Zenoh fills), a snapshot out (the event loop): :meth:`frame`. Also
    the Foxglove server's (gcs.foxglove_live), which reads :attr:`state` instead."""

    def __init__(self, serialise: bool = True, pace: Pace | None = None):
        from gcs import web_state
        self.pace = pace             # None: a frame at every fold that found samples
        self.state = web_state.live_state()
        self.cache: dict = {}        # the prediction of an unchanged estimate (web_state.now)
        self._subscribers: list = []  # Zenoh subscribers, each queueing into a ring of QUEUE_MAX samples
        self.serialise = serialise
        self.head = json.dumps({"run": None})   # the newest snapshot but its tracks, as JSON
        self._rows: dict[str, list[str]] = {}   # per track, each row as JSON (rounded), in time order
        self._last: dict[str, float] = {}       # per track, the time of the last row in _rows
        self._run = None                        # the run of the newest snapshot
        self._prediction = (None, "[]")         # the prediction rows last serialised, and their JSON
        self.generation = 0          # bumped when the tracks no longer extend the rows sent: sent whole again
        self._pending = False        # samples folded since the latest frame
        self.version = 0
        self.samples = 0
        self.frames_dropped = 0      # snapshots a client never got because it was still sending

    def subscribe(self, session, key_expr: str) -> None:
        """Samples of ``key_expr`` queued by Zenoh itself, in a ring that drops the oldest beyond
        QUEUE_MAX: no Python callback per sample (a thread woken and the GIL taken per sample, at the
        run's rate, on the cores the lockstep needs), the queue read once per fold."""
        import zenoh
        self._subscribers.append(session.declare_subscriber(key_expr, zenoh.handlers.RingChannel(QUEUE_MAX)))

    def fold(self) -> bool:
        """Fold the queued samples into the state and, if a frame is due (:attr:`pace`), serialise a
        snapshot: True if it made one."""
        from roost.bus import objects
        n, wall = 0, time.time()
        for sub in list(self._subscribers):
            while True:
                try:
                    sample = sub.try_recv()
                except Exception:   # zenoh's own error: the subscriber of a session closed at exit
                    self._subscribers.remove(sub)
                    break
                if sample is None:
                    break
                name = str(sample.key_expr)
                for _text, obj in objects(sample.payload.to_bytes()):   # one, or a batch's (roost.bus)
                    self.state.update(name, obj, wall)
                    n += 1
        self.samples += n
        self._pending = self._pending or n > 0
        if not self._pending and self.version > 0:
            return False
        view = self.state.view(time.time())
        if self.pace is not None and self.version > 0 and not self.pace.due(view.t, len(view.events), time.monotonic()):
            return False   # folded, its frame made at a later fold
        self._pending = False
        if self.serialise:
            self._serialise(view)
        self.version += 1
        return True

    def _serialise(self, view) -> None:
        """The snapshot but its tracks as JSON (:attr:`head`), and the tracks' new rows, each row
        serialised once: a frame is then the rows a client has not been sent, joined (:meth:`frame`)."""
        from gcs import web_state
        snap = web_state.now(view, self.cache)
        if snap["run"] != self._run:
            self._run, self._rows, self._last = snap["run"], {}, {}
            self.generation += 1
        for k, rows in view.tracks.items():
            have = self._rows.setdefault(k, [])
            n = len(have)
            if n and (len(rows) < n or rows[n - 1][0] != self._last[k]):
                # thinned by the state (a track longer than it keeps): every client is sent it whole again
                have.clear()
                n = 0
                self.generation += 1
            have.extend(json.dumps(r, separators=(",", ":"), allow_nan=False) for r in web_state.rounded(rows[n:]))
            if rows:
                self._last[k] = rows[-1][0]
        # the predicted path (120 rows of 8 numbers) is the same list until its estimate or plan changes
        pred = snap.pop("prediction")
        if pred is not self._prediction[0]:
            self._prediction = (pred, json.dumps(pred, separators=(",", ":"), allow_nan=False))
        head = json.dumps(snap, separators=(",", ":"), allow_nan=False, default=_none)
        self.head = f'{{"prediction":{self._prediction[1]},{head[1:]}'

    def frame(self, sent: dict) -> str:
        """The newest snapshot for one client, whose ``sent`` (a dict of its own, updated here) says
        how many rows of each track it has been sent: the rows since, or all of them (``"full":
        true``: the page replaces its tracks) at its first frame, at a new run and after a thinning.
        So a client that skipped frames (still sending) is sent every row it missed."""
        full = sent.get(None) != self.generation
        if full:
            sent.clear()
            sent[None] = self.generation
        parts = []
        for k, rows in self._rows.items():
            parts.append(f'"{k}":[{",".join(rows[sent.get(k, 0):])}]')
            sent[k] = len(rows)
        return f'{{"full":{"true" if full else "false"},"tracks":{{{",".join(parts)}}},{self.head[1:]}'


def _none(_obj):
    return None


class Server:
    def __init__(self, dirs: list[Path], live: bool, rate: float):
        from aiohttp import web
        self.web = web
        self.dirs = dirs
        self.live = live
        self.period = 1.0 / rate
        self.feed = Feed(pace=Pace(rate))
        self._new = asyncio.Event()
        self._cache: dict[int, str] = {}
        self.clients = 0             # open WebSockets
        self.app = web.Application()
        self.app.add_routes([web.get("/", self.index), web.get("/static/{name}", self.static),
                             web.get("/ws", self.ws), web.get("/api/dirs", self.api_dirs),
                             web.get("/api/dir/{i}", self.api_dir)])

    async def index(self, request):
        return self._file("index.html")

    async def static(self, request):
        return self._file(request.match_info["name"])

    def _file(self, name: str):
        if name not in PAGES:
            raise self.web.HTTPNotFound()
        return self.web.Response(body=(STATIC / name).read_bytes(), content_type=PAGES[name],
                                 headers={"Cache-Control": "no-store"})

    async def api_dirs(self, request):
        from gcs.campaign_plots import is_campaign
        return self.web.json_response({"live": self.live, "dirs": [
            {"i": i, "path": str(d), "kind": "campaign" if is_campaign(d) else "run"} for i, d in enumerate(self.dirs)]})

    async def api_dir(self, request):
        """A directory of the command line (by index: the page cannot name any other path)."""
        try:
            i = int(request.match_info["i"])
            d = self.dirs[i]
        except (ValueError, IndexError):
            raise self.web.HTTPNotFound() from None
        if i not in self._cache:
            from gcs import web_state
            from gcs.campaign_plots import is_campaign
            try:
                data = await asyncio.to_thread(web_state.campaign if is_campaign(d) else web_state.replay, d)
            except InputError as exc:
                return self.web.json_response({"error": str(exc)}, status=422)
            self._cache[i] = json.dumps(data, separators=(",", ":"), default=_none)
        return self.web.Response(text=self._cache[i], content_type="application/json")

    async def ws(self, request):
        # no permessage-deflate: on loopback it only costs this process a compression per client per frame
        ws = self.web.WebSocketResponse(heartbeat=10.0, compress=False)
        await ws.prepare(request)
        self.clients += 1
        print(f"roost web: a page connected ({self.clients} open)", flush=True)
        sender = asyncio.create_task(self._send(ws))
        try:
            async for _msg in ws:      # anything a client sends is ignored: the page commands nothing
                pass
        finally:
            sender.cancel()
            self.clients -= 1
        return ws

    async def _send(self, ws) -> None:
        sent: dict = {}    # what this client has been sent of the tracks (Feed.frame)
        version = None
        while not ws.closed:
            if self.feed.version == version:
                self._new.clear()
                await self._new.wait()
                continue
            if version is not None:
                self.feed.frames_dropped += max(0, self.feed.version - version - 1)
            version = self.feed.version
            try:
                await asyncio.wait_for(ws.send_str(self.feed.frame(sent)), SEND_TIMEOUT)
            except (asyncio.TimeoutError, ConnectionError, RuntimeError):
                await ws.close()
                return

    async def ticker(self) -> None:
        while True:
            if self.feed.fold():
                self._new.set()
            await asyncio.sleep(self.period)


def attach(endpoint: str, run: str, feed: Feed, stop: threading.Event, prog: str = "roost web",
           ready: threading.Event | None = None) -> None:
    """Open a Zenoh client (retrying until the router is up) and subscribe; runs in a thread.
    ``ready`` is set once subscribed, or at the first attempt that finds no router (the server
    need not wait for a run that has not started) or fails."""
    from roost.bus import open_client
    ready = ready or threading.Event()
    try:
        while not stop.is_set():
            try:
                session = open_client(endpoint)
            except Exception as exc:   # zenoh's own error type
                ready.set()
                if "Unable to connect" not in str(exc):
                    print(f"{prog}: --zenoh {endpoint}: {str(exc)[:200]}", file=sys.stderr, flush=True)
                    return
                stop.wait(0.5)
                continue
            for name in WATCHED:
                feed.subscribe(session, f"roost/{run}/{name}")
            ready.set()
            stop.wait()
            session.close()
            return
    finally:
        ready.set()


def start_attach(endpoint: str, run: str, feed: Feed, stop: threading.Event, prog: str) -> None:
    """:func:`attach` in a thread, returning once it is subscribed (or has found no router). So a
    server that listens only after this has seen the run from its first sample: `roost up` starts
    its viewers and waits for their port before the lockstep's clock starts."""
    ready = threading.Event()
    threading.Thread(target=attach, args=(endpoint, run, feed, stop, prog, ready), daemon=True).start()
    ready.wait(ATTACH_WAIT)


async def _serve(args, dirs: list[Path], live: bool) -> int:
    from aiohttp import web
    server = Server(dirs, live, args.rate)
    stop = threading.Event()
    if live:
        await asyncio.to_thread(start_attach, args.zenoh, args.run, server.feed, stop, "roost web")
    runner = web.AppRunner(server.app, access_log=None)
    await runner.setup()
    try:
        site = web.TCPSite(runner, args.host, args.port)
        await site.start()
    except OSError as exc:
        await runner.cleanup()
        raise InputError(f"--port {args.port}: cannot listen on {args.host}: {exc.strerror or exc}") from None
    host, port = runner.addresses[0][:2]
    print(f"roost web: http://{host}:{port}/", flush=True)
    ticker = asyncio.create_task(server.ticker())
    try:
        if args.duration is not None:
            await asyncio.sleep(args.duration)
        else:
            await asyncio.Event().wait()
    finally:
        ticker.cancel()
        stop.set()
        await runner.cleanup()
    return 0


def check_rate(rate: float, flag: str) -> None:
    """A viewer's frames per wall second: in (0, 50]."""
    if not (rate > 0 and math.isfinite(rate) and rate <= 50):
        raise InputError(f"{flag}: must be in (0, 50] frames per second, got {rate}")


def check_viewer_options(args) -> None:
    """The options every live viewer (this page, the Foxglove bridge) shares: --port, --rate, --duration."""
    if not 0 <= args.port <= 65535:
        raise InputError(f"--port: must be 0..65535, got {args.port}")
    check_rate(args.rate, "--rate")
    if args.duration is not None and not (args.duration > 0 and math.isfinite(args.duration)):
        raise InputError(f"--duration: must be > 0 seconds, got {args.duration}")


def yield_to_the_run() -> None:
    """Lower this process's CPU priority by VIEWER_NICE: a viewer must not take the run's CPU when
    both want it. Called before any thread starts (Linux's nice is per thread, inherited by the
    threads a thread starts: Zenoh's, asyncio's)."""
    import os
    os.nice(VIEWER_NICE)


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def cmd_web(args) -> int:
    import signal
    try:
        import aiohttp  # noqa: F401
    except ImportError:
        raise InputError("needs aiohttp: pip install 'roost[web]'") from None
    check_viewer_options(args)
    if not args.run or "/" in args.run:
        raise InputError(f"--run: must be a run name or '*', got {args.run!r}")
    dirs = [Path(d) for d in args.dirs]
    for d in dirs:
        from gcs.campaign_plots import is_campaign
        from gcs.rundir import SCENARIO
        if not d.is_dir() or not (is_campaign(d) or (d / SCENARIO).is_file()):
            raise InputError(f"{d}: neither a run directory of roost up nor a campaign directory")
    from roost.proc import start_lifeline
    yield_to_the_run()
    start_lifeline(getattr(args, "lifeline", None))
    signal.signal(signal.SIGTERM, _terminate)
    live = not dirs or args.zenoh is not None   # directories alone: a replay server, no Zenoh
    args.zenoh = args.zenoh or DEFAULT_ZENOH
    return asyncio.run(_serve(args, dirs, live))
