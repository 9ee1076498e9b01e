"""Does watching slow the run? `roost up --speedup max`'s real-time factor with live viewers attached
against without, in one run of this script, the cases interleaved round by round
(their order rotated from one round to the next).

The cases (``--cases``, default all):

- ``none``: `roost up` alone (the Chromium of the bench is open but idle, on about:blank);
- ``server``: `roost up --web 0` and two WebSocket readers (a process of this script) that take every
  frame and parse nothing: the page server's own cost, no browser;
- ``pages``: `roost up --web PORT` and two windows of one headless Chromium open on its page before
  the run starts (loaded from a `roost web` of the bench's on that port, which then stops; the pages
  reconnect to the run's server as it comes), each drawing every frame it is sent (the page's budget:
  a factor ≥ 0.9 × ``none``'s);
- ``undrawn``: the same two windows with their drawing switched off (``document.hidden`` forced true:
  the page still takes and parses every frame, and draws nothing), so that ``pages`` − ``undrawn``
  is the browser's rendering and ``undrawn`` − ``server`` the browser's receiving and parsing;
- ``late``: ``pages``, but the two windows opened once `roost up` has printed the page's address:
  the loading of both pages falls inside the run;
- ``foxglove``: `roost up --foxglove 0` and one Foxglove ws-protocol client (a process of this
  script) subscribed to every channel.

A case may name its viewer's rate: ``pages@1`` is ``pages`` at `roost up --viewer-rate 1`
(``--rate`` sets it for the cases that name none; without either, the viewers' defaults).

Each run prints its factor (summary.json: ``realtime_factor``, sim s per wall s of the lockstep) and
the CPU seconds taken by the lockstep (`roost up` with its router and recorder, the aircraft, the
drone, the guidance service), the viewer's server, the Chromium processes and the readers, from
/proc: over the whole `roost up`, until the viewer listens (its start-up, before the lockstep starts),
and while the lockstep's clock ran (from the recorder's wall time of the drone's first truth sample,
for the run's wall_time: what the factor sees); and, with pages, how long before that first tick
both were connected. The end: each case's median factor, its ratio to ``none``'s (and round by
round), and the median CPU seconds.

    .venv/bin/python bench/bench_web.py [--scenario scenarios/scenario1.yaml] [--repeat 3] [--rate R]
        [--cases none,server,pages,undrawn,late,foxglove] [--cases none,pages@4,pages@2,pages@1]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import statistics
import subprocess
import sys
import socket
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from roost.udp import free_port
from tests.browser_support import chromium, data, wait_for, wait_http
from tests.support import roost_cmd

CASES = ("none", "server", "pages", "undrawn", "late", "foxglove")
PAGES = ("pages", "undrawn", "late")
GROUPS = ("lockstep", "server", "chromium", "readers")
LOCKSTEP = ("roost-aircraft", "roost-drone", "roost-guidance", "sitl.aircraft", "sitl.drone", "guidance_service.service")
SAMPLE_PERIOD = 0.2          # wall s between two reads of the processes' CPU times


def cpu_seconds(pid: int) -> float | None:
    """User + system CPU time of a live process (/proc/<pid>/stat, clock ticks); None once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def descendants(pid: int) -> set[int]:
    """``pid`` and every process below it (by the parent pids of /proc)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    out, todo = {pid}, [pid]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p and c not in out]
        out.update(kids)
        todo.extend(kids)
    return out


def group_of(pid: int, up: int) -> str | None:
    if pid == up:
        return "lockstep"
    try:
        cmd = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return None
    if any(name in cmd for name in LOCKSTEP):
        return "lockstep"
    if " web " in cmd or " foxglove " in cmd:
        return "server"
    return None


class CpuWatch:
    """Samples the CPU time of every process of the run (and of the browser and the readers) every
    SAMPLE_PERIOD wall s; a process's share is its last reading less its first (less its reading at
    the start for a process that was already running)."""

    def __init__(self, up: int, browser: int | None):
        self.up, self.browser, self.readers = up, browser, None
        self.first: dict[int, float] = {}
        self.last: dict[int, float] = {}
        self.group: dict[int, str] = {}
        self.series: list[tuple[float, dict[str, float]]] = []   # (wall, CPU s per group so far)
        self._stop = threading.Event()
        self._sample(start=True)
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _sample(self, start: bool = False) -> None:
        pids = {p: g for p in descendants(self.up) if (g := group_of(p, self.up))}
        if self.browser is not None:
            pids.update({p: "chromium" for p in descendants(self.browser)})
        if self.readers is not None:
            pids.update({p: "readers" for p in descendants(self.readers)})
        for pid, group in pids.items():
            cpu = cpu_seconds(pid)
            if cpu is None:
                continue
            if pid not in self.first:
                # a process already running when the run began counts from then, a new one from 0
                self.first[pid] = cpu if start else 0.0
            self.last[pid] = cpu
            self.group[pid] = group

    def _loop(self) -> None:
        while not self._stop.wait(SAMPLE_PERIOD):
            self._sample()
            self.series.append((time.time(), self.totals()))

    def between(self, t0: float, t1: float) -> dict[str, float]:
        """CPU seconds per group between wall times t0 and t1 (time.time()), interpolated between
        the samples either side of each."""
        def at(t):
            ts = [w for w, _ in self.series]
            i = next((k for k, w in enumerate(ts) if w >= t), len(ts) - 1)
            if i == 0 or ts[i] <= t:
                return self.series[i][1]
            (wa, a), (wb, b) = self.series[i - 1], self.series[i]
            return {g: a[g] + (b[g] - a[g]) * (t - wa) / (wb - wa) for g in GROUPS}
        if not self.series:
            return dict.fromkeys(GROUPS, 0.0)
        a, b = at(t0), at(t1)
        return {g: b[g] - a[g] for g in GROUPS}

    def totals(self) -> dict[str, float]:
        """CPU seconds per group so far (as of the last sample)."""
        out = dict.fromkeys(GROUPS, 0.0)
        for pid, group in list(self.group.items()):
            out[group] += self.last[pid] - self.first[pid]
        return out

    def now(self) -> dict[str, float]:
        """CPU seconds per group up to this moment (a sample taken now)."""
        self._sample()
        return self.totals()

    def stop(self) -> dict[str, float]:
        self._stop.set()
        self._thread.join()
        self._sample()
        return self.totals()


def run(spec: str, scenario: str, out: Path, browser, rate: float | None) -> dict:
    """One `roost up --speedup max` of case ``spec``; its summary with "cpu" (seconds per group) and "shown"."""
    case, _, named = spec.partition("@")
    rate = float(named) if named else rate
    argv = roost_cmd() + ["up", scenario, "--speedup", "max", "--free-ports", "--run-dir", str(out / "run"),
                          "--summary", str(out / "s.json")]
    if case in PAGES:
        port = free_port(kind=socket.SOCK_STREAM)
        if case != "late":
            open_pages(browser, port, drawn=case != "undrawn")
        argv += ["--web", str(port)]
    elif case != "none":
        argv += ["--foxglove" if case == "foxglove" else "--web", "0"]
    if case != "none" and rate is not None:
        argv += ["--viewer-rate", str(rate)]
    env = dict(os.environ, ROOST_RUN=f"benchweb-{os.getpid()}-{out.name}")
    up = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                          start_new_session=True)
    watch = CpuWatch(up.pid, browser.service.process.pid)
    readers, startup, connected = None, dict.fromkeys(GROUPS, 0.0), None
    try:
        if case != "none":
            # `roost up` prints the address once its viewer listens, before the lockstep starts:
            # the CPU taken until then is the viewer's start-up, outside the run's clock
            url = next(line for line in up.stdout if "://" in line).split()[-1]
            startup = watch.now()
        if case in ("server", "foxglove"):
            readers = subprocess.Popen([sys.executable, __file__, "--reader", case, url], stdin=subprocess.DEVNULL)
            watch.readers = readers.pid
        elif case == "late":
            open_pages(browser, port, drawn=True, before=False)
        if case in PAGES:
            connected = pages_connected(out / "run" / "web.log", 2)
        _, err = up.communicate(timeout=900)
        cpu = watch.stop()
        shown = close_pages(browser) if case in PAGES else []
    finally:
        if up.poll() is None:
            up.kill()
            up.wait()
        if readers is not None:
            readers.terminate()
            readers.wait(10)
    if up.returncode not in (0, 1) or not (out / "s.json").exists():
        raise SystemExit(f"roost up failed: {err[-400:]}")
    s = json.loads((out / "s.json").read_text())
    s["cpu"], s["shown"], s["startup"] = cpu, shown, startup
    first = first_tick(out / "run")
    s["lead"] = None if connected is None or first is None else first - connected
    # the CPU taken while the lockstep's clock ran (its first tick to the verdict): what the factor sees
    s["run_cpu"] = watch.between(first, first + s["wall_time"]) if first and s["wall_time"] else None
    return s


def pages_connected(log: Path, n: int, timeout: float = 30.0) -> float | None:
    """The wall time (time.time()) at which the server's log says ``n`` pages are connected."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            if f"a page connected ({n} open)" in log.read_text(errors="replace"):
                return time.time()
        except OSError:
            pass
        time.sleep(0.05)
    return None


def first_tick(run_dir: Path) -> float | None:
    """The wall time at which the run's recorder heard the drone's first truth sample: the lockstep's start."""
    from gcs.recorder import TELEMETRY, records
    return next((wall for key, _p, wall in records(run_dir / TELEMETRY) if key.endswith("/truth/drone")), None)


HIDDEN = "Object.defineProperty(document, 'hidden', {get: () => true});"


def open_pages(browser, port: int, drawn: bool, before: bool = True) -> None:
    """Two windows on the page at ``port``. ``before`` the run: a `roost web` of its own serves the
    page to them and stops, and the pages reconnect to the run's server when it comes."""
    url = f"http://127.0.0.1:{port}/"
    loader = None
    if before:
        loader = subprocess.Popen(roost_cmd() + ["web", "--zenoh", f"tcp/127.0.0.1:{free_port(kind=1)}",
                                                 "--port", str(port), "--duration", "60"],
                                  stdout=subprocess.DEVNULL)
    try:
        if not wait_http(url, 30):
            raise SystemExit(f"roost web: nothing answers at {url}")
        for i in range(2):
            if i:
                browser.switch_to.new_window("window")   # two windows: both pages visible, both drawing
            if not drawn:   # before the page's script runs: it sees a hidden document and draws nothing
                script = browser.execute_cdp_cmd("Page.addScriptToEvaluateOnNewDocument",
                                                 {"source": HIDDEN})["identifier"]
                if i == 0:   # the second window's goes with the window
                    browser.hidden_script = script
            browser.get(url)
            wait_for(lambda: browser.find_element("id", "conn").text.startswith("live:"), 10)
    finally:
        if loader is not None:
            loader.terminate()
            loader.wait(10)
    if loader is not None:
        time.sleep(2)   # Chromium done loading and idle before the run starts


def close_pages(browser) -> list:
    """The last sim t each page showed, then back to one blank window."""
    last = []
    for handle in browser.window_handles[::-1]:
        browser.switch_to.window(handle)
        last.append(data(browser).get("t"))
        if len(browser.window_handles) > 1:
            browser.close()
    browser.switch_to.window(browser.window_handles[0])
    if getattr(browser, "hidden_script", None):
        browser.execute_cdp_cmd("Page.removeScriptToEvaluateOnNewDocument", {"identifier": browser.hidden_script})
        browser.hidden_script = None
    browser.get("about:blank")
    return last


# --- the readers: a process of their own, so that their CPU is measured apart -------------------------

async def read_web(url: str, n: int = 2) -> None:
    import aiohttp

    async def one(session):
        async with session.ws_connect(url.rstrip("/") + "/ws", max_msg_size=0) as ws:
            async for _msg in ws:
                pass
    async with aiohttp.ClientSession() as session:
        await asyncio.gather(*(one(session) for _ in range(n)))


async def read_foxglove(url: str) -> None:
    import websockets
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=["foxglove.sdk.v1"], max_size=None)
            break
        except OSError:
            await asyncio.sleep(0.2)
    async with ws:
        subs = 0
        async for frame in ws:
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    new = [{"id": (subs := subs + 1), "channelId": ch["id"]} for ch in msg["channels"]]
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))


def reader(kind: str, url: str) -> int:
    try:
        asyncio.run(read_web(url) if kind == "server" else read_foxglove(url))
    except Exception:   # the run ended and its server went away
        pass
    return 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "scenario1.yaml"))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--rate", type=float, help="the viewers' --rate (default: theirs)")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--reader", nargs=2, metavar=("KIND", "URL"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.reader:
        return reader(*args.reader)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(1))   # the browser and the runs closed on the way out
    cases = args.cases.split(",")
    if not {c.partition("@")[0] for c in cases} <= set(CASES) or "none" not in cases:
        raise SystemExit(f"--cases: a list of {', '.join(CASES)}, with none, got {args.cases!r}")
    print(f"load average {os.getloadavg()[0]:.2f}; scenario {args.scenario}; --speedup max; "
          f"viewer rate {args.rate or 'default'}", flush=True)
    results: dict[str, list[dict]] = {c: [] for c in cases}
    with tempfile.TemporaryDirectory() as tmp, chromium() as browser:
        browser.get("about:blank")
        time.sleep(5)   # Chromium's own start-up, before the first run
        for i in range(args.repeat):
            # the order rotated round by round: no case always runs first, or right after another
            for case in cases[i % len(cases):] + cases[:i % len(cases)]:
                s = run(case, args.scenario, Path(tmp) / f"{case.replace('@', '-')}-{i}", browser, args.rate)
                cpu = ", ".join(f"{g} {v:.1f}" for g, v in s["cpu"].items())
                factor = s["realtime_factor"]
                lead = "" if s["lead"] is None else f"; pages connected {s['lead']:.2f} s before the first tick"
                during = ", ".join(f"{g} {v:.2f}" for g, v in (s["run_cpu"] or {}).items())
                print(f"  round {i + 1} {case:<9} factor {factor if factor is None else round(factor, 2)} "
                      f"({s['outcome']}), lockstep wall {s['wall_time']:.3f} s; CPU s: {cpu} (server's start-up "
                      f"{s['startup']['server']:.1f}); while the clock ran: {during}{lead}; pages showed t "
                      f"{s['shown']}; load {os.getloadavg()[0]:.2f}", flush=True)
                if factor is not None:
                    results[case].append(s)
    base = statistics.median(s["realtime_factor"] for s in results["none"])
    for case in cases:
        rs = results[case]
        if not rs:
            print(f"{case:<9} no run gave a factor")
            continue
        m = statistics.median(s["realtime_factor"] for s in rs)
        cpu = ", ".join(f"{g} {statistics.median(s['cpu'][g] for s in rs):.1f}" for g in GROUPS)
        runs = [s["run_cpu"] for s in rs if s["run_cpu"]]
        during = ", ".join(f"{g} {statistics.median(r[g] for r in runs):.2f}" for g in GROUPS) if runs else "-"
        pairs = [p["realtime_factor"] / n["realtime_factor"] for p, n in zip(rs, results["none"])]
        print(f"{case:<9} median factor {m:.2f} of {len(rs)}, ratio to none {m / base:.3f} (round by round "
              f"{', '.join(f'{r:.2f}' for r in pairs)}); median CPU s: {cpu}; while the clock ran: {during}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
