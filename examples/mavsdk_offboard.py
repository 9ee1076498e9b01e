"""Fly Roost's drone with your own offboard code, through unmodified MAVSDK (pip install mavsdk).

    .venv/bin/roost up scenarios/scenario1.yaml --realtime --without guidance --insecure &
    .venv/bin/python examples/mavsdk_offboard.py [--url udpout://127.0.0.1:14540] [--north 30 --east -20 --up 5]

Connects to the drone's offboard port as PX4's companion computers do, arms it, streams a position
setpoint, starts offboard, flies to the point (metres from where it is) and holds it, printing the
distance. MAVSDK does not sign, hence `--insecure` on `roost up` (docs/vehicle.md, Security).
"""

import argparse
import math
import time

from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import Offboard, PositionNedYaw
from mavsdk.plugins.telemetry import Telemetry


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="udpout://127.0.0.1:14540")
    p.add_argument("--north", type=float, default=30.0)
    p.add_argument("--east", type=float, default=-20.0)
    p.add_argument("--up", type=float, default=5.0)
    p.add_argument("--seconds", type=float, default=30.0, help="wall seconds to fly there and hold")
    args = p.parse_args()

    mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
    if mavsdk.add_any_connection(args.url) != ConnectionResult.SUCCESS:
        print(f"cannot open {args.url}")
        return 1
    drone = None
    while drone is None:   # the drone is system 1 (the aircraft it lands on is system 2)
        drone = next((s for s in mavsdk.get_systems() if s.get_system_id() == 1 and s.has_autopilot()), None)
        time.sleep(0.2)
    telemetry, action, offboard = Telemetry(drone), Action(drone), Offboard(drone)
    while math.isnan(telemetry.position_velocity_ned().position.north_m):
        time.sleep(0.1)
    here = telemetry.position_velocity_ned().position
    target = (here.north_m + args.north, here.east_m + args.east, here.down_m - args.up)
    print(f"flight mode {telemetry.flight_mode().name}; flying to NED {target[0]:.1f} {target[1]:.1f} {target[2]:.1f}",
          flush=True)
    action.arm()
    offboard.set_position_ned(PositionNedYaw(*target, 0.0))   # MAVSDK streams it from here on
    offboard.start()
    end = time.monotonic() + args.seconds
    while time.monotonic() < end:
        pos = telemetry.position_velocity_ned().position
        d = math.dist((pos.north_m, pos.east_m, pos.down_m), target)
        print(f"{telemetry.flight_mode().name:9} distance {d:6.2f} m", flush=True)
        time.sleep(1.0)
    offboard.stop()   # the vehicle holds where it is (HOLD)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
