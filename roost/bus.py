"""Zenoh: keys, payloads and session set-up (docs/protocol.md), in one place.

Keys live under ``roost/<run>/``; payloads are JSON objects with a ``t`` field (sim seconds):

| key                  | publisher         | payload (besides t)                                            |
|----------------------|-------------------|----------------------------------------------------------------|
| clock                | drone SITL        | tick (control tick index)                                      |
| aircraft/ack         | aircraft          | tick: its broadcasts due at that tick have been sent           |
| truth/aircraft       | aircraft          | position [x,y,z], velocity, psi (mission frame)                   |
| truth/drone          | drone SITL        | position, velocity, u (the acceleration flown), failsafe, battery |
| guidance/estimate    | guidance service  | q {x0..rho}, cov 6×6, iterations, converged, residual_rms, samples |
| guidance/nav         | guidance service  | x [r; v], P 6×6, position_sigma                                |
| guidance/plan        | guidance service  | phase, predicted_miss_sigma, touchdown_time, pad, pad_velocity, distance_to_pad, t_last_aircraft, t_comms_lost, samples |
| events               | drone SITL        | source, name, text (and for the verdict: outcome, miss_distance, relative_speed, clock_tick) |
| events/guidance      | guidance service  | source, name, text                                             |
| guidance/history     | guidance service  | samples [[t, x, y, z, ψ], ...]: the aircraft's broadcasts received since the last one |
| stats/<process>      | each process      | counters (sent, received, rejected by kind) at the end of a run |
| counters/<process>   | each process      | links: the same counters so far, every COUNTERS_PERIOD of sim time (for the monitor) |
| alive/<process>/<pid> | each process     | no payload: a Zenoh liveliness token, held while the process's session lives |

A sample's payload may also be several such objects, one per line (JSON Lines): :meth:`Bus.put`
gathers the samples of a key that nobody waits for (:data:`BATCHED`: the clock between the
aircraft's broadcasts, truth, guidance, counters) for up to :data:`BATCH_WINDOW` of wall time and
puts them as one sample, since each sample costs the router, every subscriber and the publisher's
own Zenoh threads some 200 µs of CPU (docs/performance.md). The window is one for all keys, so the
samples of one tick go together; the first after a window without any goes at once, so at real
time nothing waits. Every reader unpacks them (:func:`objects`): the
recorder writes one record per object, so a recording is the same either way.

The liveliness tokens (:meth:`Bus.declare_alive`, :meth:`Bus.watch_alive`) tell a process that
waits for a peer whether the peer's process still exists: the router withdraws a token when the
session that declared it ends (the process exits or is killed, its TCP connection closes) or misses
its lease (10 s), and keeps it while the process is merely stopped or starved of CPU. The drone's
lockstep gives up on a peer quickly only once its token is withdrawn (sitl/drone.py).

``truth/**`` is for the judge and the ground station only; the guidance service never subscribes
to it (a test checks its subscriptions).

The bus is authenticated and authorised by Zenoh itself (docs/security.md, "The run bus"): with a
credentials directory (:func:`write_credentials`, ``ROOST_BUS_CREDENTIALS``) the router takes only
clients that log in with a user and password of that run (``transport/auth/usrpwd``), and its access
control lets each user put only its own keys (:data:`PUBLISHES`): only the drone puts ``clock`` and
the verdict's ``events``, only the aircraft ``aircraft/ack``; an ``observer`` may subscribe, not put;
each user may hold liveliness tokens under ``alive/<user>/`` only.
"""

from __future__ import annotations

import json
import math
import os
import secrets
import time
from pathlib import Path
from typing import Any, Callable

import zenoh

from roost.errors import InputError
from roost.wire import ZENOH_ROUTER

KEYS = ("clock", "aircraft/ack", "truth/aircraft", "truth/drone", "guidance/estimate", "guidance/nav",
        "guidance/plan", "guidance/history", "events", "stats", "counters", "alive")
COUNTERS_PERIOD = 1.0   # s of sim time between counters/<process>
# The keys whose samples may wait (names or prefixes): no process waits for them, and at --speedup
# max each comes hundreds of times a second. The clock the drone waits on is put with now=True.
BATCHED = ("clock", "truth/", "guidance/", "counters/")
BATCH_WINDOW = 0.05     # s of wall time: the longest a batched sample waits for the next put


def key(run: str, name: str) -> str:
    return f"roost/{run}/{name}"


# --- who may put what ---------------------------------------------------------------------------

CREDENTIALS_ENV = "ROOST_BUS_CREDENTIALS"   # the directory of a run's bus credentials
DICTIONARY = "bus.dict"                     # the router's user:password lines
ROUTER_CONFIG = "zenohd.json5"              # the same router configuration, for `zenohd -c`
# Each user's keys to put (under roost/<run>/); everyone authenticated may subscribe to the run.
PUBLISHES = {
    "drone": ("clock", "events", "truth/drone", "truth/target_sensor", "stats/drone", "counters/drone"),
    "aircraft": ("aircraft/ack", "truth/aircraft", "stats/aircraft", "counters/aircraft"),
    "guidance": ("guidance/**", "events/guidance", "stats/guidance", "counters/guidance"),
    "observer": (),   # roost monitor, roost record, any web or Foxglove bridge
}


def _credential_file(directory: str | Path, user: str) -> Path:
    return Path(directory) / f"{user}.bus"


def _write_private(path: Path, text: str) -> None:
    # Whole or not at all (written aside, then renamed): compose's router starts as soon as its
    # configuration file exists, and must never read half of it.
    part = path.with_name(f".{path.name}.part")
    fd = os.open(part, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(part, path)


def access_control(run: str = "*") -> dict:
    """The router's ``access_control`` section: deny by default; each user puts only its keys of run
    ``run`` (``*``: any run) and declares liveliness tokens only under ``alive/<user>/``, and receives
    and subscribes to the run's keys and tokens."""
    everyone = sorted(PUBLISHES)
    rules = [{"id": "subscribe", "messages": ["declare_subscriber"], "flows": ["ingress", "egress"],
              "permission": "allow", "key_exprs": [key(run, "**")]},
             {"id": "receive", "messages": ["put"], "flows": ["egress"], "permission": "allow",
              "key_exprs": [key(run, "**")]},
             {"id": "watch_alive", "messages": ["declare_liveliness_subscriber", "liveliness_query"],
              "flows": ["ingress", "egress"], "permission": "allow", "key_exprs": [key(run, "alive/**")]},
             {"id": "told_alive", "messages": ["liveliness_token"], "flows": ["egress"], "permission": "allow",
              "key_exprs": [key(run, "alive/**")]}]
    policies = []
    for user in everyone:
        # One policy per user: that user's subscriptions, what it receives, its own keys to put and
        # its own tokens (a process that could hold another's token would keep its peers waiting).
        mine = ["subscribe", "receive", "watch_alive", "told_alive", f"alive_{user}"]
        rules.append({"id": f"alive_{user}", "messages": ["liveliness_token"], "flows": ["ingress"],
                      "permission": "allow", "key_exprs": [key(run, f"alive/{user}/**")]})
        if PUBLISHES[user]:
            rules.append({"id": f"put_{user}", "messages": ["put"], "flows": ["ingress"], "permission": "allow",
                          "key_exprs": [key(run, name) for name in PUBLISHES[user]]})
            mine.append(f"put_{user}")
        policies.append({"id": user, "rules": mine, "subjects": [user]})
    return {"enabled": True, "default_permission": "deny", "rules": rules,
            "subjects": [{"id": user, "usernames": [user]} for user in everyone], "policies": policies}


def router_settings(directory: str | Path, run: str = "*") -> dict:
    """What the router adds to its configuration for an authenticated run: usrpwd with the run's
    dictionary, and :func:`access_control`."""
    return {"transport": {"auth": {"usrpwd": {"dictionary_file": str(Path(directory).resolve() / DICTIONARY)}}},
            "access_control": access_control(run)}


def write_credentials(directory: str | Path, run: str = "*", listen: str = "tcp/0.0.0.0:7447") -> Path:
    """Fresh bus credentials for a run in ``directory`` (each file readable by its owner only): one
    ``<user>.bus`` per user of :data:`PUBLISHES` (``user:password``), the router's dictionary, and
    ``zenohd.json5``, the whole router configuration (listening on ``listen``) for `zenohd -c`,
    written last: once it exists, every other file is in place (docker-compose.yml's router waits
    for it)."""
    directory = Path(directory)
    directory.mkdir(mode=0o700, parents=True, exist_ok=True)
    lines = []
    for user in sorted(PUBLISHES):
        line = f"{user}:{secrets.token_hex(16)}"
        _write_private(_credential_file(directory, user), line + "\n")
        lines.append(line)
    _write_private(directory / DICTIONARY, "\n".join(lines) + "\n")
    config = {"mode": "router", "listen": {"endpoints": [listen]},
              "scouting": {"multicast": {"enabled": False}}, **router_settings(directory, run)}
    _write_private(directory / ROUTER_CONFIG, json.dumps(config, indent=2) + "\n")
    return directory


def credentials_dir(directory: str | Path | None = None) -> Path | None:
    """``directory``, else ``ROOST_BUS_CREDENTIALS``, else None (an open bus)."""
    found = directory or os.environ.get(CREDENTIALS_ENV) or None
    return None if found is None else Path(found)


def _login(directory: Path, user: str) -> dict:
    path = _credential_file(directory, user)
    try:
        name, sep, password = path.read_text().strip().partition(":")
    except OSError as exc:
        raise InputError(f"{CREDENTIALS_ENV}: cannot read {path}: {exc.strerror or exc}") from None
    if not sep or name != user or not password:
        raise InputError(f"{path}: must be one line USER:PASSWORD for user {user!r}")
    return {"user": name, "password": password}


def _config(mode: str, endpoint: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints" if mode == "router" else "connect/endpoints", json.dumps([endpoint]))
    # Loopback only: no multicast scouting, no gossip towards other hosts.
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if mode != "router":
        cfg.insert_json5("listen/endpoints", "[]")
    return cfg


def open_client(endpoint: str = ZENOH_ROUTER, user: str = "observer", credentials: str | Path | None = None) -> zenoh.Session:
    """A client session connected to the router at ``endpoint``, logged in as ``user`` when the run
    has bus credentials (``credentials`` or ``ROOST_BUS_CREDENTIALS``)."""
    cfg = _config("client", endpoint)
    directory = credentials_dir(credentials)
    if directory is not None:
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(_login(directory, user)))
    return zenoh.open(cfg)


def open_router(endpoint: str = ZENOH_ROUTER, credentials: str | Path | None = None, run: str = "*") -> zenoh.Session:
    """An embedded router (what `zenohd` is in docker-compose) listening on ``endpoint``; with bus
    credentials (``credentials`` or ``ROOST_BUS_CREDENTIALS``) it takes only their users, each
    putting only its own keys of run ``run``."""
    cfg = _config("router", endpoint)
    directory = credentials_dir(credentials)
    if directory is not None:
        settings = router_settings(directory, run)
        cfg.insert_json5("transport/auth/usrpwd", json.dumps(settings["transport"]["auth"]["usrpwd"]))
        cfg.insert_json5("access_control", json.dumps(settings["access_control"]))
    return zenoh.open(cfg)


def _clean(obj: Any) -> Any:
    # JSON has no NaN/Inf: they become null, so a subscriber's parser never chokes.
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _clean(obj.tolist())
    return obj


def _plain(obj: Any) -> Any:
    if hasattr(obj, "tolist"):   # numpy arrays and scalars
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")


def encode(payload: dict) -> bytes:
    try:
        # The common case, finite numbers only, without walking the payload in Python first.
        return json.dumps(payload, separators=(",", ":"), allow_nan=False, default=_plain).encode()
    except ValueError:
        return json.dumps(_clean(payload), separators=(",", ":")).encode()


def decode(data: bytes) -> dict | None:
    """The JSON object of a sample, or None for anything else (hostile or garbled input)."""
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError):
        return None
    return obj if isinstance(obj, dict) else None


def objects(data: bytes) -> list[tuple[str, dict]]:
    """The JSON objects of a sample with their text: one, or one per line of a batch
    (:meth:`Bus.put`); [] for anything else (hostile or garbled input, a batch with a garbled line)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        return []
    lines = text.split("\n") if "\n" in text else [text]
    out = []
    for line in lines:
        try:
            obj = json.loads(line)
        except ValueError:
            obj = None
        if not isinstance(obj, dict):
            # not a batch after all: one object written over several lines is one sample
            whole = decode(data) if len(lines) > 1 else None
            return [] if whole is None else [(json.dumps(whole, separators=(",", ":")), whole)]
        # The text as sent, unless a character in it would end a line of a JSON Lines file.
        out.append((line if line.isprintable() else json.dumps(obj, separators=(",", ":")), obj))
    return out


ALIVE = "alive"


class Liveness:
    """The liveliness tokens of one user's processes, as the router reports them (from Zenoh's thread)."""

    def __init__(self):
        self._held: set[str] = set()
        self.seen = False   # a token was ever held: a process of that user was on the bus

    def on_sample(self, sample) -> None:
        name = str(sample.key_expr)
        if sample.kind == zenoh.SampleKind.PUT:
            self._held.add(name)
            self.seen = True
        else:
            self._held.discard(name)

    @property
    def held(self) -> frozenset[str]:
        """The tokens held now, by key."""
        return frozenset(self._held)

    @property
    def gone(self) -> bool:
        """A process of that user was on the bus, and none is now."""
        return self.seen and not self._held


class Bus:
    """A run's publishers and subscribers on one session."""

    def __init__(self, session: zenoh.Session, run: str):
        self.session = session
        self.run = run
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self._tokens: list[Any] = []
        self.subscriptions: list[str] = []   # key expressions subscribed to (the no-truth test reads it)
        self._sent_any = False
        self._held: list | None = None
        self._pending: dict[str, list[bytes]] = {}   # batched samples not yet put, by key
        self._flushed_at = -math.inf                 # wall time the batch window last let them go

    def put(self, name: str, payload: dict, now: bool = False) -> None:
        """Put ``payload`` on ``name``; a key of :data:`BATCHED` may wait up to BATCH_WINDOW for the
        next ones, unless ``now`` (a peer waits for it). A sample that does not wait goes after every
        waiting one (its key's in the same sample)."""
        # In the caller's thread: a publisher thread costs the lockstep more in GIL hand-overs than
        # the puts it takes off the critical path (docs/performance.md). Encoded now, so a held
        # sample is the payload as it was, whatever its arrays become.
        self._sent_any = True
        data = encode(payload)
        if not now and name.startswith(BATCHED):
            self._pending.setdefault(name, []).append(data)
            if self._held is None:
                self._put_due(time.perf_counter())
        elif self._held is None:
            self._put_now(name, data)
        else:
            self._held.append((name, data))

    def _put_now(self, name: str, data: bytes) -> None:
        # Every waiting sample first: a process's samples keep their order around those that someone
        # waits for (the verdict comes after the last truth, an ack after the clocks before it).
        for other in [n for n in self._pending if n != name]:
            self._put(other)
        self._put(name, data)

    def _put(self, name: str, data: bytes | None = None) -> None:
        """Put ``name``'s waiting samples and ``data``, as one sample."""
        pending = self._pending.pop(name, None)
        if pending:
            if data is not None:
                pending.append(data)
            data = b"\n".join(pending)
        if data is None:
            return
        pub = self._pubs.get(name)
        if pub is None:
            pub = self._pubs[name] = self.session.declare_publisher(key(self.run, name))
        pub.put(data)

    def _put_due(self, wall: float) -> None:
        # One window for all keys, not one per key: the samples of one tick (an estimate and the plan
        # that says when comms were lost) reach a viewer together, not up to a window apart.
        if wall - self._flushed_at >= BATCH_WINDOW:
            for name in list(self._pending):
                self._put(name)
            self._flushed_at = wall

    def hold(self) -> None:
        """Keep the samples put from now on until :meth:`release`: a process that answers its peer
        first and publishes after does not make the peer wait for Zenoh (each put wakes the
        session's own threads, which on a loaded machine take the core)."""
        if self._held is None:
            self._held = []

    def release(self) -> None:
        """Put the held samples, in the order they were put, and the batched ones that have waited
        BATCH_WINDOW."""
        held, self._held = self._held or [], None
        for name, data in held:
            self._put_now(name, data)
        if self._pending:
            self._put_due(time.perf_counter())

    def flush(self) -> None:
        """Put every sample still waiting."""
        self.release()
        for name in list(self._pending):
            self._put(name)

    def declare_alive(self, user: str) -> None:
        """Hold the liveliness token ``alive/<user>/<pid>`` while this session lives (the process id
        keeps a restarted process's token apart from its predecessor's)."""
        self._tokens.append(self.session.liveliness().declare_token(key(self.run, f"{ALIVE}/{user}/{os.getpid()}")))

    def watch_alive(self, user: str) -> "Liveness":
        """Whether a process of ``user`` holds its token, kept up to date from the router."""
        live = Liveness()
        self._subs.append(self.session.liveliness().declare_subscriber(key(self.run, f"{ALIVE}/{user}/**"),
                                                                       live.on_sample, history=True))
        return live

    def subscribe(self, name: str, callback: Callable[[str, dict], None]) -> None:
        expr = key(self.run, name)

        def _on(sample) -> None:
            name = str(sample.key_expr)
            for _text, obj in objects(sample.payload.to_bytes()):
                callback(name, obj)

        self._subs.append(self.session.declare_subscriber(expr, _on))
        self.subscriptions.append(expr)

    def close(self, linger: float = 0.05) -> None:
        """Give the router ``linger`` s to take the last samples put (if any), then close."""
        self.flush()
        if self._sent_any:
            time.sleep(linger)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self._subs.clear()
        for token in self._tokens:
            try:
                token.undeclare()
            except Exception:
                pass
        self._tokens.clear()
        try:
            self.session.close()
        except Exception:
            pass
