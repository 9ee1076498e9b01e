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
| events               | any               | source, name, text (and for the verdict: outcome, miss_distance, relative_speed) |
| stats/<process>      | each process      | counters (sent, received, rejected by kind) at the end of a run |
| counters/<process>   | each process      | links: the same counters so far, every COUNTERS_PERIOD of sim time (for the monitor) |

``truth/**`` is for the judge and the ground station only; the guidance service never subscribes
to it (a test checks its subscriptions).
"""

from __future__ import annotations

import json
import math
import time
from typing import Any, Callable

import zenoh

from roost.wire import ZENOH_ROUTER

KEYS = ("clock", "aircraft/ack", "truth/aircraft", "truth/drone", "guidance/estimate", "guidance/nav",
        "guidance/plan", "events", "stats", "counters")
COUNTERS_PERIOD = 1.0   # s of sim time between counters/<process>


def key(run: str, name: str) -> str:
    return f"roost/{run}/{name}"


def _config(mode: str, endpoint: str) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints" if mode == "router" else "connect/endpoints", json.dumps([endpoint]))
    # Loopback only: no multicast scouting, no gossip towards other hosts.
    cfg.insert_json5("scouting/multicast/enabled", "false")
    if mode != "router":
        cfg.insert_json5("listen/endpoints", "[]")
    return cfg


def open_client(endpoint: str = ZENOH_ROUTER) -> zenoh.Session:
    """A client session connected to the router at ``endpoint``."""
    return zenoh.open(_config("client", endpoint))


def open_router(endpoint: str = ZENOH_ROUTER) -> zenoh.Session:
    """An embedded router (what `zenohd` is in docker-compose) listening on ``endpoint``."""
    return zenoh.open(_config("router", endpoint))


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


class Bus:
    """A run's publishers and subscribers on one session."""

    def __init__(self, session: zenoh.Session, run: str):
        self.session = session
        self.run = run
        self._pubs: dict[str, Any] = {}
        self._subs: list[Any] = []
        self.subscriptions: list[str] = []   # key expressions subscribed to (the no-truth test reads it)
        self._sent_any = False

    def put(self, name: str, payload: dict) -> None:
        # At once, in the caller's thread: a publisher thread costs the lockstep more in GIL hand-overs
        # than the puts it takes off the critical path (docs/performance.md).
        self._sent_any = True
        pub = self._pubs.get(name)
        if pub is None:
            pub = self._pubs[name] = self.session.declare_publisher(key(self.run, name))
        pub.put(encode(payload))

    def subscribe(self, name: str, callback: Callable[[str, dict], None]) -> None:
        expr = key(self.run, name)

        def _on(sample) -> None:
            obj = decode(sample.payload.to_bytes())
            if obj is not None:
                callback(str(sample.key_expr), obj)

        self._subs.append(self.session.declare_subscriber(expr, _on))
        self.subscriptions.append(expr)

    def close(self, linger: float = 0.05) -> None:
        """Give the router ``linger`` s to take the last samples put (if any), then close."""
        if self._sent_any:
            time.sleep(linger)
        for s in self._subs:
            try:
                s.undeclare()
            except Exception:
                pass
        self._subs.clear()
        try:
            self.session.close()
        except Exception:
            pass
