"""MAVLink 2 message signing: where the keys come from, and how a pymavlink codec signs, verifies
and sorts what it rejects.

Two keys (32 bytes each, the MAVLink 2 secret), each found in this order, never in code:

| key | signs | environment (hex, then file) | scenario | `roost up` writes |
|---|---|---|---|---|
| command link | the drone's link (guidance service, ground stations) | ``ROOST_SIGNING_KEY``, ``ROOST_SIGNING_KEY_FILE``, ``ROOST_SIGNING_PASSPHRASE`` | ``link.signing_key_file`` | ``signing.key`` |
| fleet | the aircraft's broadcasts | ``ROOST_FLEET_KEY``, ``ROOST_FLEET_KEY_FILE`` | ``link.fleet_key_file`` | ``fleet.key`` |

The hex variable holds 64 hex digits; a key file 32 raw bytes or 64 hex digits; a scenario's file is
relative to the scenario. ``ROOST_FLEET_KEY=off`` says "no fleet key" outright (it wins over the
scenario, and `roost up` then writes none): the aircraft broadcasts unsigned, as a vehicle of
another owner would. `roost up` writes a fresh random key (mode 0600) to the run directory for each
key none of these sets, and hands it to the processes through the ``*_FILE`` variable; a process
started on its own with no key runs its link unsigned and says so on stderr, except the command link:
without its key the drone and the guidance service refuse to start unless told ``--insecure``.
``ROOST_SIGNING_PASSPHRASE`` gives the command link the SHA-256 of a passphrase, as MAVProxy's
``signing key PASSPHRASE`` and ArduPilot derive it, so a ground station can sign with the same key.

Verification uses pymavlink's own machinery (``MAVLink.signing``: secret_key, link_id, timestamp,
sign_outgoing, allow_unsigned_callback) with one change: pymavlink's ``check_signature`` records a
frame's timestamp for its stream *before* it checks the hash, so one forged frame with a wrong key
and a timestamp far in the future would make every later genuine frame look like a replay. Here the
hash is checked first and only an authentic frame moves its stream's timestamp forward. Rejects are
sorted into ``unsigned``, ``bad_signature`` (wrong key or altered bytes) and ``replayed`` (a timestamp
not newer than the last authentic one of the same stream, or a new stream over a minute old).
"""

from __future__ import annotations

import hashlib
import hmac
import os
import secrets
import struct
import time
from collections import deque
from pathlib import Path
from typing import Callable

from roost import mavcodec
from roost.errors import InputError

KEY_BYTES = 32
ENV_KEY = "ROOST_SIGNING_KEY"
ENV_KEY_FILE = "ROOST_SIGNING_KEY_FILE"
ENV_PASSPHRASE = "ROOST_SIGNING_PASSPHRASE"
KEY_FILE_NAME = "signing.key"
FLEET_ENV_KEY = "ROOST_FLEET_KEY"
FLEET_ENV_KEY_FILE = "ROOST_FLEET_KEY_FILE"
FLEET_KEY_FILE_NAME = "fleet.key"
OFF = "off"

# Link ids (the first byte of a signature): with the sender's sysid/compid they name its stream.
GUIDANCE_LINK_ID, DRONE_LINK_ID, AIRCRAFT_LINK_ID = 0, 1, 2

# MAVLink signing timestamps count 10 µs units since 2015-01-01 00:00:00 UTC.
_EPOCH_2015 = 1420070400
_TICKS_PER_S = 100_000
_NEW_STREAM_SLACK = 60 * _TICKS_PER_S   # the MAVLink rule: a new stream may be up to a minute behind
_SIGNED_TAIL = 13                        # link id (1) + timestamp (6) + signature (6)

UNSIGNED, BAD_SIGNATURE, REPLAYED = "unsigned", "bad_signature", "replayed"
KINDS = (UNSIGNED, BAD_SIGNATURE, REPLAYED)


class SigningKeyError(InputError):
    """A signing key that cannot be used (missing file, wrong length, not hex)."""


def parse_key(data: bytes, what: str) -> bytes:
    """32 raw bytes, or 64 hex digits (whitespace around them ignored) → the 32-byte key."""
    if len(data) == KEY_BYTES:
        return bytes(data)
    text = data.strip()
    if len(text) == 2 * KEY_BYTES:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (ValueError, UnicodeDecodeError):
            pass
    raise SigningKeyError(f"{what}: must hold {KEY_BYTES} bytes (raw, or {2 * KEY_BYTES} hex digits), "
                    f"got {len(data)} bytes")


def read_key(path: str | Path, what: str | None = None) -> bytes:
    what = what or str(path)
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise SigningKeyError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    return parse_key(data, what)


def _key_from(env: dict, hex_var: str, file_var: str, scenario_key_file: str | None, scenario_key: str,
              may_be_off: bool = False, passphrase_var: str | None = None) -> bytes | None:
    value = env.get(hex_var, "")
    if may_be_off and value.strip().lower() == OFF:
        return None
    if value:
        return parse_key(value.encode(), hex_var)
    if env.get(file_var, ""):
        return read_key(env[file_var], file_var)
    if passphrase_var and env.get(passphrase_var, ""):
        return passphrase_key(env[passphrase_var])
    if scenario_key_file:
        return read_key(scenario_key_file, scenario_key)
    return None


def key_from(environ: dict | None = None, scenario_key_file: str | None = None) -> bytes | None:
    """The command-link key by the precedence above, or None when none is configured."""
    env = os.environ if environ is None else environ
    return _key_from(env, ENV_KEY, ENV_KEY_FILE, scenario_key_file, "link.signing_key_file",
                     passphrase_var=ENV_PASSPHRASE)


def fleet_key_from(environ: dict | None = None, scenario_key_file: str | None = None) -> bytes | None:
    """The fleet key (the aircraft's broadcasts) by the precedence above, or None (none, or ``off``)."""
    env = os.environ if environ is None else environ
    return _key_from(env, FLEET_ENV_KEY, FLEET_ENV_KEY_FILE, scenario_key_file, "link.fleet_key_file", True)


def fleet_key_off(environ: dict | None = None) -> bool:
    env = os.environ if environ is None else environ
    return env.get(FLEET_ENV_KEY, "").strip().lower() == OFF


def passphrase_key(passphrase: str) -> bytes:
    """The key of a passphrase: its SHA-256 (MAVProxy's and ArduPilot's derivation)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def write_new_key(directory: str | Path, name: str = KEY_FILE_NAME) -> Path:
    """A fresh random key in ``directory/name``, readable by its owner only.

    Written beside and renamed over the old one, so a process reading the key (a container that
    starts or restarts meanwhile) sees the old key or the new one, never a part."""
    path = Path(directory) / name
    tmp = path.with_name(f".{name}.{os.getpid()}.tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(secrets.token_hex(KEY_BYTES) + "\n")
    os.replace(tmp, path)
    return path


def timestamp_now(clock: Callable[[], float] = time.time) -> int:
    return int((clock() - _EPOCH_2015) * _TICKS_PER_S)


class Signer:
    """Signing state of one pymavlink codec; ``rejects`` holds the kind of each refused frame, in order.

    ``accept_unsigned(msg_id)`` says which unsigned messages this end still takes (none by default).
    The outgoing timestamp starts at the wall clock (so a restarted process is newer than its former
    self) or at ``start_timestamp`` if that is later, and grows by one per frame signed.
    """

    def __init__(self, mav, key: bytes, link_id: int, *, accept_unsigned: Callable[[int], bool] | None = None,
                 start_timestamp: int = 0):
        if len(key) != KEY_BYTES:
            raise SigningKeyError(f"signing key: must be {KEY_BYTES} bytes, got {len(key)}")
        self.mav = mav
        self.key = bytes(key)
        self.accept_unsigned = accept_unsigned or (lambda _msg_id: False)
        self.rejects: deque[str] = deque()
        self._pending: str | None = None
        s = mav.signing
        s.secret_key = self.key
        s.link_id = int(link_id) & 0xFF
        s.timestamp = max(timestamp_now(), int(start_timestamp))
        s.sign_outgoing = True
        s.allow_unsigned_callback = self._unsigned
        mav.check_signature = self._check   # instance attribute: pymavlink calls self.check_signature

    @property
    def timestamp(self) -> int:
        return self.mav.signing.timestamp

    def catch_up(self, clock: Callable[[], float] = time.time) -> None:
        """Move the outgoing timestamp up to the wall clock. pymavlink only counts it up by one per
        frame, so a sender that signs less than 100 000 frames a second falls behind real time, and a
        receiver started (or restarted) more than a minute later would take its stream for a replay."""
        s = self.mav.signing
        s.timestamp = max(s.timestamp, timestamp_now(clock))

    def _check(self, msgbuf, src_system: int, src_component: int) -> bool:
        s = self.mav.signing
        expected = mavcodec.signature(self.key, memoryview(msgbuf)[:-6])
        if not hmac.compare_digest(expected, bytes(msgbuf[-6:])):
            self._pending = BAD_SIGNATURE
            return False
        link_id = msgbuf[-_SIGNED_TAIL]
        lo, hi = struct.unpack("<IH", bytes(msgbuf[-12:-6]))
        stamp = lo + (hi << 32)
        stream = (link_id, src_system, src_component)
        last = s.stream_timestamps.get(stream)
        if (last is not None and stamp <= last) or (last is None and stamp + _NEW_STREAM_SLACK < s.timestamp):
            self._pending = REPLAYED
            return False
        s.stream_timestamps[stream] = stamp
        s.timestamp = max(s.timestamp, stamp)
        return True

    def _unsigned(self, _mav, msg_id: int) -> bool:
        # pymavlink asks this both for unsigned frames and for signed frames that failed _check.
        if self._pending is not None:
            kind, self._pending = self._pending, None
            self.rejects.append(kind)
            return False
        if self.accept_unsigned(msg_id):
            return True
        self.rejects.append(UNSIGNED)
        return False

    def heard(self) -> dict[tuple[int, int, int], int]:
        """The newest authentic timestamp of each stream heard, (link id, sysid, compid) → stamp. The
        dict itself, not a copy: read it, do not change it."""
        return self.mav.signing.stream_timestamps

    def remember(self, streams: dict[tuple[int, int, int], int]) -> None:
        """Take up streams heard by a former self (a journal): anything not newer is then a replay.
        Without it a restarted receiver takes any frame up to a minute old on a stream it has not
        heard yet, and a recording of the aircraft's broadcasts would be heard as the aircraft."""
        known = self.mav.signing.stream_timestamps
        for stream, stamp in streams.items():
            known[stream] = max(int(stamp), known.get(stream, 0))

    def take_reject(self) -> str:
        """The kind of the oldest refused frame not yet counted (pymavlink reports only 'Invalid signature')."""
        return self.rejects.popleft() if self.rejects else BAD_SIGNATURE


def enable(mav, key: bytes | None, link_id: int, **kw) -> Signer | None:
    """Sign and verify on ``mav`` with ``key``; None (unsigned link) when there is no key."""
    if key is None:
        return None
    signer = Signer(mav, key, link_id, **kw)
    mav.roost_signer = signer
    return signer


def reject_kind(mav) -> str:
    """For wire.parse_datagram: the kind of the signature reject pymavlink just reported."""
    signer = getattr(mav, "roost_signer", None)
    return signer.take_reject() if signer is not None else BAD_SIGNATURE
