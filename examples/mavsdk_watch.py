"""Watch a Roost run from a ground station with unmodified MAVSDK (pip install mavsdk); it only reads.

    .venv/bin/roost up scenarios/scenario1.yaml --realtime &
    .venv/bin/python examples/mavsdk_watch.py [--url udpin://127.0.0.1:14550]

Listens where both vehicles send ground-station traffic and prints, once a second, the drone's
flight mode, armed and landed state, position, speed and battery, and every status text, until it
has landed. Reading needs no key: a signed link answers requests to anyone.
"""

import argparse
import math
import time

from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.telemetry import LandedState, Telemetry


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="udpin://127.0.0.1:14550")
    args = p.parse_args()
    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    if mavsdk.add_any_connection(args.url) != ConnectionResult.SUCCESS:
        print(f"cannot open {args.url}")
        return 1
    drone = None
    while drone is None:
        drone = next((s for s in mavsdk.get_systems() if s.get_system_id() == 1 and s.has_autopilot()), None)
        time.sleep(0.2)
    telemetry = Telemetry(drone)
    telemetry.subscribe_status_text(lambda text, _ud: print(f"  [{text.type.name}] {text.text}"))
    while True:
        pos, vel, bat = telemetry.position(), telemetry.velocity_ned(), telemetry.battery()
        landed = telemetry.landed_state()
        print(f"{telemetry.flight_mode().name:9} armed={telemetry.armed()!s:5} {landed.name:9} "
              f"alt {pos.relative_altitude_m:6.1f} m  speed {math.hypot(vel.north_m_s, vel.east_m_s):5.1f} m/s  "
              f"battery {bat.remaining_percent:5.1f} %")
        if landed == LandedState.ON_GROUND:
            return 0
        time.sleep(1.0)


if __name__ == "__main__":
    raise SystemExit(main())
