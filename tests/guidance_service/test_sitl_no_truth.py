"""The guidance service is the drone's brain: it must never listen to the truth (docs/protocol.md)."""

from __future__ import annotations

from guidance_service import service
from roost import bus, udp
from tests.support import SCENARIOS


def test_the_guidance_service_subscribes_to_no_truth_key():
    endpoint = f"tcp/127.0.0.1:{udp.free_port(kind=1)}"
    router = bus.open_router(endpoint)
    try:
        args = service.build_parser().parse_args([
            str(SCENARIOS / "scenario1.yaml"), "--run", "brain", "--zenoh", endpoint,
            "--guidance-udp", f"127.0.0.1:{udp.free_port()}", "--drone-udp", f"127.0.0.1:{udp.free_port()}",
            "--gcs-udp", f"127.0.0.1:{udp.free_port()}", "--insecure"])
        svc = service.Service(args)
        try:
            subs = svc.bus.subscriptions
            assert subs, "the service subscribes to the verdict at least"
            assert all("truth" not in s and not s.endswith("**") and "*" not in s for s in subs), subs
            assert subs == [bus.key("brain", "events")]
        finally:
            svc.bus.close()
            svc.aircraft.close()
            svc.drone.close()
    finally:
        router.close()
