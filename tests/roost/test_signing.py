"""MAVLink 2 signing on the guidance ↔ drone link: what is accepted, what is refused, and why."""

from __future__ import annotations

import os

import pytest
from hypothesis import given, settings, strategies as st

from roost import signing, wire

KEY = bytes(range(32))
OTHER = bytes(range(1, 33))


def _pair(key_out=KEY, key_in=KEY, link_id=0):
    out = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    if key_out is not None:
        signing.enable(out, key_out, link_id)
    inp = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(inp, key_in, 1)
    return out, inp


def _frame(mav, t=1.0, u=(0.0, 0.0, 1.0)) -> bytes:
    data = wire.setpoint(t, u).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    return data


def test_genuine_is_accepted_and_its_copy_is_a_replay():
    out, inp = _pair()
    data = _frame(out)
    msgs, rejects = wire.parse_datagram(inp, data)
    assert len(msgs) == 1 and rejects == []
    assert wire.decode_setpoint(msgs[0])[0] == 1.0
    assert wire.parse_datagram(inp, data) == ([], ["replayed"])
    msgs, rejects = wire.parse_datagram(inp, _frame(out, 1.02))
    assert len(msgs) == 1 and rejects == []


def test_unsigned_and_wrong_key_are_refused_and_told_apart():
    _, inp = _pair()
    unsigned = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    forger = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(forger, OTHER, 0)
    assert wire.parse_datagram(inp, _frame(unsigned)) == ([], ["unsigned"])
    assert wire.parse_datagram(inp, _frame(forger)) == ([], ["bad_signature"])


def test_forged_future_timestamp_does_not_lock_out_the_genuine_sender():
    # pymavlink's own check records the timestamp before checking the hash; ours must not.
    out, inp = _pair()
    forger = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(forger, OTHER, 0)
    forger.signing.timestamp = 2 ** 48 - 10
    assert wire.parse_datagram(inp, _frame(forger)) == ([], ["bad_signature"])
    msgs, rejects = wire.parse_datagram(inp, _frame(out))
    assert len(msgs) == 1 and rejects == []


def test_new_stream_more_than_a_minute_old_is_a_replay():
    out, inp = _pair()
    out.signing.timestamp = inp.signing.timestamp - 61 * 100_000
    assert wire.parse_datagram(inp, _frame(out)) == ([], ["replayed"])
    out.signing.timestamp = inp.signing.timestamp - 59 * 100_000
    assert len(wire.parse_datagram(inp, _frame(out))[0]) == 1


def test_restarted_sender_is_newer_than_its_former_self():
    out, inp = _pair()
    for k in range(50):
        assert len(wire.parse_datagram(inp, _frame(out, 0.02 * k))[0]) == 1
    # A fresh process starts at the wall clock, or past the last timestamp its journal recorded.
    again = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(again, KEY, 0, start_timestamp=out.signing.timestamp)
    assert again.signing.timestamp >= out.signing.timestamp
    assert len(wire.parse_datagram(inp, _frame(again, 5.0))[0]) == 1


def test_unsigned_exceptions_are_explicit():
    inp = wire.new_mav(wire.DRONE_SYSID, wire.DRONE_COMPID)
    signing.enable(inp, KEY, 1, accept_unsigned=lambda msg_id: msg_id == wire.mavlink.MAVLINK_MSG_ID_HEARTBEAT)
    plain = wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
    hb = wire.heartbeat(wire.mavlink.MAV_TYPE_FIXED_WING, wire.mavlink.MAV_AUTOPILOT_GENERIC).pack(plain)
    assert len(wire.parse_datagram(inp, hb)[0]) == 1
    assert wire.parse_datagram(inp, _frame(plain)) == ([], ["unsigned"])


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.data())
def test_any_change_to_a_signed_frame_is_refused(data):
    out, inp = _pair()
    frame = bytearray(_frame(out, 2.0, (1.0, -2.0, 0.5)))
    i = data.draw(st.integers(0, len(frame) - 1), label="byte")
    flip = data.draw(st.integers(1, 255), label="xor")
    frame[i] ^= flip
    msgs, rejects = wire.parse_datagram(inp, bytes(frame))
    assert msgs == [] and rejects


def test_key_sources_and_their_errors(tmp_path):
    hexfile = tmp_path / "k.hex"
    hexfile.write_text(KEY.hex() + "\n")
    raw = tmp_path / "k.bin"
    raw.write_bytes(OTHER)
    assert signing.key_from({signing.ENV_KEY: OTHER.hex(), signing.ENV_KEY_FILE: str(hexfile)}) == OTHER
    assert signing.key_from({signing.ENV_KEY_FILE: str(hexfile)}, str(raw)) == KEY
    assert signing.key_from({}, str(raw)) == OTHER
    assert signing.key_from({}) is None
    short = tmp_path / "short"
    short.write_bytes(b"abc")
    with pytest.raises(signing.SigningKeyError, match=r"^link.signing_key_file: must hold 32 bytes .* got 3 bytes$"):
        signing.key_from({}, str(short))
    with pytest.raises(signing.SigningKeyError, match="ROOST_SIGNING_KEY: must hold 32 bytes"):
        signing.key_from({signing.ENV_KEY: "zz" * 32})
    with pytest.raises(signing.SigningKeyError, match="ROOST_SIGNING_KEY_FILE: cannot read"):
        signing.key_from({signing.ENV_KEY_FILE: str(tmp_path / "missing")})


def test_generated_key_is_private_and_random(tmp_path):
    a = signing.write_new_key(tmp_path)
    assert a.stat().st_mode & 0o077 == 0
    k1 = signing.read_key(a)
    (tmp_path / "b").mkdir()
    k2 = signing.read_key(signing.write_new_key(tmp_path / "b"))
    assert len(k1) == 32 and k1 != k2 and os.path.basename(a) == signing.KEY_FILE_NAME


def test_a_new_key_replaces_the_old_file_whole_and_private(tmp_path):
    """Each run's fresh key (the compose recorder rewrites it in a shared volume) is a new file renamed
    over the old one: private even where the old file was readable by all, and nothing left beside it."""
    old = tmp_path / signing.KEY_FILE_NAME
    old.write_text("00" * 32 + "\n")
    old.chmod(0o644)
    inode = old.stat().st_ino
    path = signing.write_new_key(tmp_path)
    assert path == old and path.stat().st_mode & 0o077 == 0 and path.stat().st_ino != inode
    assert signing.read_key(path) != bytes(32)
    assert [p.name for p in tmp_path.iterdir()] == [signing.KEY_FILE_NAME]


def test_scenario_names_a_key_file_relative_to_itself(tmp_path):
    import yaml

    from roost import scenario
    from tests.support import SCENARIOS

    raw = yaml.safe_load((SCENARIOS / "scenario1.yaml").read_text())
    (tmp_path / "link.key").write_text(KEY.hex())
    raw["link"] = {"signing_key_file": "link.key"}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    scn = scenario.load(path)
    assert signing.key_from({}, scn.link.signing_key_file) == KEY
    assert scenario.to_dict(scn)["link"] == {"signing_key_file": str((tmp_path / "link.key").resolve())}
    (tmp_path / "link.key").write_text("00" * 31)
    with pytest.raises(scenario.ScenarioError, match=r"s.yaml: link.signing_key_file: must hold 32 bytes"):
        scenario.load(path)
    raw["link"] = {"signing_key": "link.key"}
    path.write_text(yaml.safe_dump(raw))
    with pytest.raises(scenario.ScenarioError, match=r"s.yaml: link.signing_key: unknown key"):
        scenario.load(path)


def test_fleet_key_sources_off_and_errors(tmp_path):
    hexfile = tmp_path / "fleet.hex"
    hexfile.write_text(KEY.hex())
    raw = tmp_path / "fleet.bin"
    raw.write_bytes(OTHER)
    env = {signing.FLEET_ENV_KEY: OTHER.hex(), signing.FLEET_ENV_KEY_FILE: str(hexfile)}
    assert signing.fleet_key_from(env) == OTHER
    assert signing.fleet_key_from({signing.FLEET_ENV_KEY_FILE: str(hexfile)}, str(raw)) == KEY
    assert signing.fleet_key_from({}, str(raw)) == OTHER
    # the command-link variables are not the fleet's, nor the other way round
    assert signing.fleet_key_from({signing.ENV_KEY: KEY.hex()}) is None
    assert signing.key_from({signing.FLEET_ENV_KEY: KEY.hex()}) is None
    # "off" wins over a scenario's key file: broadcasts unsigned, on purpose
    assert signing.fleet_key_from({signing.FLEET_ENV_KEY: " OFF "}, str(raw)) is None
    assert signing.fleet_key_off({signing.FLEET_ENV_KEY: "off"}) and not signing.fleet_key_off({})
    with pytest.raises(signing.SigningKeyError, match="^ROOST_FLEET_KEY: must hold 32 bytes"):
        signing.fleet_key_from({signing.FLEET_ENV_KEY: "12" * 31})
    hexfile.write_text("00")
    with pytest.raises(signing.SigningKeyError, match="^link.fleet_key_file: must hold 32 bytes"):
        signing.fleet_key_from({}, str(hexfile))
    assert os.path.basename(signing.write_new_key(tmp_path, signing.FLEET_KEY_FILE_NAME)) == "fleet.key"


def test_scenario_names_a_fleet_key_file(tmp_path):
    import yaml

    from roost import scenario
    from tests.support import SCENARIOS

    raw = yaml.safe_load((SCENARIOS / "scenario1.yaml").read_text())
    (tmp_path / "fleet.key").write_text(OTHER.hex())
    (tmp_path / "link.key").write_text(KEY.hex())
    raw["link"] = {"fleet_key_file": "fleet.key", "signing_key_file": "link.key"}
    path = tmp_path / "s.yaml"
    path.write_text(yaml.safe_dump(raw))
    scn = scenario.load(path)
    assert signing.fleet_key_from({}, scn.link.fleet_key_file) == OTHER
    assert signing.key_from({}, scn.link.signing_key_file) == KEY
    assert scenario.to_dict(scn)["link"]["fleet_key_file"] == str((tmp_path / "fleet.key").resolve())
    assert scenario.parse(scenario.to_dict(scn)).link == scn.link
    (tmp_path / "fleet.key").write_text("00" * 31)
    with pytest.raises(scenario.ScenarioError, match=r"s.yaml: link.fleet_key_file: must hold 32 bytes"):
        scenario.load(path)


def test_a_slow_sender_keeps_its_timestamp_at_the_wall_clock():
    """pymavlink counts a sender's timestamp up by one per frame (10 µs); a receiver started more than
    a minute later takes a stream that far behind for a replay. catch_up() keeps it at the clock."""
    out = wire.new_mav(wire.AIRCRAFT_SYSID, wire.AIRCRAFT_COMPID)
    now = [1.8e9]
    signer = signing.enable(out, KEY, signing.AIRCRAFT_LINK_ID)
    out.signing.timestamp = signing.timestamp_now(lambda: now[0])
    now[0] += 120.0                                   # two minutes of a few frames only
    late = wire.new_mav(wire.GUIDANCE_SYSID, wire.GUIDANCE_COMPID)
    signing.enable(late, KEY, signing.GUIDANCE_LINK_ID)
    late.signing.timestamp = signing.timestamp_now(lambda: now[0])
    hb = wire.heartbeat(wire.mavlink.MAV_TYPE_FIXED_WING, wire.mavlink.MAV_AUTOPILOT_GENERIC)
    assert wire.parse_datagram(late, hb.pack(out)) == ([], ["replayed"])
    signer.catch_up(lambda: now[0])
    msgs, rejects = wire.parse_datagram(late, hb.pack(out))
    assert len(msgs) == 1 and rejects == []
