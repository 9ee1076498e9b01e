"""The drone as a MAVLink vehicle: pure protocol modules, the drone process only routes messages here.

- modes: flight modes and their PX4 main/sub-mode encoding in HEARTBEAT.custom_mode;
- params: the vehicle's parameter table (each entry bound to the value the world flies with);
- control: offboard setpoints (type masks, frames) and the vehicle's own position/velocity controller;
- protocol: commands, parameters, mission, status messages, streams, and the signing policy.

docs/vehicle.md lists every message, command and parameter handled and every deviation from PX4.
"""
