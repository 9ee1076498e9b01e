"""The run bus's refusals, counted from the Zenoh router's own log (docs/security.md, "The run bus").

Zenoh 1.10.2 drops a denied put inside the router and counts it nowhere it exposes: no admin-space
statistic (the wheel is built without them), no callback. Its access-control interceptor does log
every decision it takes, at trace level, one line per message, and the user/password check logs
every login it refuses, at debug level. The router process (`roost-router --refusals`) runs with
:data:`LOG_FILTER` and feeds each line of that log to :class:`Refusals`.

What a line means (eclipse-zenoh 1.10.2; a test holds these forms):

- ``<zid> on Interface(lo)+Username(<user>)+... is unauthorized to Put (ingress) on <key>``: a put
  from ``user`` denied; ``Using cached result: <zid> is unauthorized to Put (ingress) on <key>``: the
  same, for a key expression the router has declared (a publisher), naming only the session's zid.
- ``ACL (ingress): caching permissions for `<key>```: the router computing a declared key's
  decisions once, one line per kind of message; its Put line, the first on that thread after this
  one, is no sample and is not counted.
- ``UsrPwd extension - Recv InitSyn. Expected extension.``: a client without credentials;
  ``Recv OpenSyn. Invalid password.``, ``Invalid user.``: a wrong login. Each is one refused
  connection attempt.

So every put the access control denied is counted, by login and key, and every connection refused
at login, by kind. What cannot be counted: a stranger whose connection never reached the router's
login (a closed port, nothing listening yet).
"""

from __future__ import annotations

import re
from collections import Counter, defaultdict

LOG_FILTER = ("zenoh::net::routing::interceptor::access_control=trace,"
              "zenoh_transport::unicast::establishment::accept=debug")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_THREAD = re.compile(r"ThreadId\((\d+)\)")
_PUT = re.compile(r"(?:Using cached result: )?([0-9a-f]+)(?: on \S*?Username\(([^)]*)\)\S*)? is (un)?authorized "
                  r"to Put \(ingress\) on (\S+)")
LOGINS = {"Expected extension": "no_credentials", "Invalid password": "wrong_password", "Invalid user": "unknown_user"}


class Refusals:
    """Counts of what the router refused, fed one log line at a time."""

    def __init__(self) -> None:
        self.puts: dict[str, Counter] = defaultdict(Counter)   # login -> key -> denied puts
        self.logins: Counter = Counter()                       # kind -> refused connection attempts
        self._users: dict[str, str] = {}                       # session zid -> login
        self._caching: set[str] = set()                        # threads inside a cache computation

    def feed(self, line: str) -> None:
        if "Put (ingress)" in line:
            # Most lines are puts allowed, one per sample on the bus: one that names no login, while no
            # cache computation is pending, changes nothing, and is not parsed.
            if "is authorized to Put" in line and "Username(" not in line and not self._caching:
                return
            self._decision(_ANSI.sub("", line))
        elif "caching permissions" in line and "(ingress)" in line:
            thread = _THREAD.search(line)
            self._caching.add(thread.group(1) if thread else "")
        elif "UsrPwd extension - Recv" in line:
            for text, kind in LOGINS.items():
                if text in line:
                    self.logins[kind] += 1

    def _decision(self, line: str) -> None:
        m = _PUT.search(line)
        if m is None:
            return
        zid, user, denied, key = m.groups()
        if user:
            self._users[zid] = user
        thread = _THREAD.search(line)
        thread = thread.group(1) if thread else ""
        if thread in self._caching:   # the cache computation's own Put line: no sample
            self._caching.discard(thread)
            return
        if denied:
            self.puts[self._users.get(zid, zid)][key] += 1

    def as_dict(self) -> dict:
        """``{"puts": {login: {key: n}}, "puts_total": n, "logins": {kind: n}, "logins_total": n}``."""
        puts = {user: dict(sorted(keys.items())) for user, keys in sorted(self.puts.items())}
        return {"puts": puts, "puts_total": sum(sum(k.values()) for k in self.puts.values()),
                "logins": dict(sorted(self.logins.items())), "logins_total": sum(self.logins.values())}
