"""Foxglove, as Foxglove itself would see the run: a WebSocket client of our own speaking Foxglove's
ws-protocol (advertise, subscribe, binary message data; the subprotocol foxglove-sdk 0.30 names
foxglove.sdk.v1, the successor of foxglove.websocket.v1) to `roost up --foxglove`, decoding
the protobuf messages with the schemas the server advertises; and telemetry.mcap's typed channels
read back with the mcap reader and decoded the same way."""

from __future__ import annotations

import asyncio
import base64
import json
import struct
import time

import pytest

from gcs import foxglove_msgs, mcaplog
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env, zenoh_watch
from tests.support import ROOT

pytest.importorskip("foxglove", reason="foxglove-sdk is not installed (pip install -e '.[test]')")
pytest.importorskip("websockets", reason="websockets is not installed (pip install -e '.[test]')")
pytest.importorskip("google.protobuf", reason="protobuf is not installed (pip install -e '.[test]')")

SHORT = SITL_SCENARIOS / "sitl_short.yaml"
SUBPROTOCOL = "foxglove.sdk.v1"


def message_class(schema_name: str, descriptor_set: bytes):
    """The protobuf class of ``schema_name`` from a serialised FileDescriptorSet."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
    fds = descriptor_pb2.FileDescriptorSet.FromString(descriptor_set)
    pool = descriptor_pool.DescriptorPool()
    for fd in fds.file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema_name))


async def listen(url: str, want: set[str], timeout: float) -> tuple[dict, dict]:
    """Subscribe to every advertised channel; (channels by topic, topic → decoded messages) once
    every topic of ``want`` has given a message, or at ``timeout`` wall s."""
    import websockets
    deadline = time.monotonic() + timeout
    while True:
        try:
            ws = await websockets.connect(url, subprotocols=[SUBPROTOCOL], max_size=None)
            break
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.2)
    channels, classes, subs, got = {}, {}, {}, {}
    async with ws:
        assert ws.subprotocol == SUBPROTOCOL
        while time.monotonic() < deadline and not want <= {t for t, m in got.items() if m}:
            try:
                frame = await asyncio.wait_for(ws.recv(), max(0.1, deadline - time.monotonic()))
            except asyncio.TimeoutError:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        channels[ch["topic"]] = ch
                        classes[ch["id"]] = message_class(ch["schemaName"], base64.b64decode(ch["schema"]))
                        sub = len(subs) + 1
                        subs[sub] = ch
                        new.append({"id": sub, "channelId": ch["id"]})
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            assert frame[0] == 0x01      # message data: opcode, subscription id, receive time, payload
            sub, _log_time = struct.unpack_from("<IQ", frame, 1)
            ch = subs[sub]
            got.setdefault(ch["topic"], []).append(classes[ch["id"]].FromString(frame[13:]))
    return channels, got


def _t(stamp) -> float:
    return stamp.seconds + stamp.nanos * 1e-9


def test_a_foxglove_client_receives_the_typed_channels_live_with_their_covariances(tmp_path):
    env = free_env()
    with RoostUp(tmp_path, SHORT, "--foxglove", "0", "--speedup", "2", env=env) as up:
        line = up.proc.stdout.readline().strip()
        assert line.startswith("roost up: Foxglove WebSocket at"), line
        watch, seen = zenoh_watch(env["ROOST_ZENOH"], up.run, ("guidance/nav", "truth/drone"),
                                  credentials=up.run_dir / "bus")
        channels, got = asyncio.run(listen(line.split()[-1], set(foxglove_msgs.TOPICS), 150))
        rc, _, err = up.wait(150)
        watch.close()
    assert rc == 0, err
    assert {t: channels[t]["schemaName"] for t in foxglove_msgs.TOPICS} == {
        **{t: "foxglove.LocationFix" for t in foxglove_msgs.LOCATION_TOPICS},
        "/tf": "foxglove.FrameTransforms", "/scene": "foxglove.SceneUpdate"}
    assert set(foxglove_msgs.TOPICS) <= set(got), sorted(got)
    # the drone filter's fix carries its covariance P_r, in ENU, as the guidance service published it
    nav = {round(p["t"], 6): p for p in seen["guidance/nav"]}
    checked = 0
    for fix in got["/drone/estimate"]:
        p = nav.get(round(_t(fix.timestamp), 6))
        if p is None:
            continue
        P = [row[:3] for row in p["P"][:3]]
        assert list(fix.position_covariance) == pytest.approx(foxglove_msgs.enu_cov(P), rel=1e-12, abs=1e-15)
        assert fix.position_covariance_type == 3        # KNOWN
        checked += 1
    assert checked > 0
    # the drone's transform is its true position, east-north-up
    truth = {round(p["t"], 6): p["position"] for p in seen["truth/drone"]}
    tf = [(tr, truth.get(round(_t(tr.timestamp), 6))) for m in got["/tf"] for tr in m.transforms
          if tr.child_frame_id == "drone"]
    tf = [(tr, p) for tr, p in tf if p is not None]
    assert tf and all([tr.translation.x, tr.translation.y, tr.translation.z] == pytest.approx(foxglove_msgs.enu(p))
                      for tr, p in tf)
    # the predicted aircraft fix's covariance grows after comms loss
    pred = [fix.position_covariance[0] + fix.position_covariance[4] for fix in got["/aircraft/predicted"]]
    assert pred[-1] > pred[0] > 0
    scene = got["/scene"][-1]
    assert {e.id for e in scene.entities} >= {"predicted_path"} and scene.entities[0].spheres


def test_telemetry_mcap_holds_the_typed_channels_with_their_schemas(tmp_path):
    from mcap.reader import make_reader
    env = free_env()
    with RoostUp(tmp_path, SHORT, env=env) as up:
        rc, _, err = up.wait(180)
    assert rc == 0, err
    path = up.run_dir / mcaplog.MCAP
    schemas = mcaplog.schemas(path)
    for topic in foxglove_msgs.TOPICS:
        name, encoding, n = schemas[topic]
        assert encoding == "protobuf" and name.startswith("foxglove.") and n > 0, (topic, schemas[topic])
    decoded = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(topics=list(foxglove_msgs.TOPICS)):
            cls = decoded.setdefault(channel.topic, [message_class(schema.name, schema.data), []])
            cls[1].append(cls[0].FromString(message.data))
    fix = decoded["/drone/truth"][1][-1]
    assert 40 < fix.latitude < 45 and -85 < fix.longitude < -80      # near the scenario's origin
    est = decoded["/drone/estimate"][1][-1]
    assert est.position_covariance_type == 3 and est.position_covariance[0] > 0
    assert decoded["/pad/predicted"][1][-1].position_covariance[0] > 0


def test_the_ready_made_layout_shows_the_published_topics():
    layout = json.loads((ROOT / "docs" / "web" / "foxglove_layout.json").read_text())
    text = json.dumps(layout["configById"])
    used = {t for t in foxglove_msgs.TOPICS if f'"{t}' in text}
    assert used >= set(foxglove_msgs.LOCATION_TOPICS) | {"/scene"}
    panels = set(layout["configById"])

    def leaves(node):
        return {node} if isinstance(node, str) else leaves(node["first"]) | leaves(node["second"])
    assert leaves(layout["layout"]) == panels
