"""The octocopter (docs/problem.md; docs/octocopter.md): a six-degree-of-freedom rigid body with eight rotors.

Frames. The mission frame (x north, y east, z up) is left-handed, and a rigid body's cross products and
rotation matrices are only right in a right-handed frame, so everything in this package works in
world NED (x north, y east, z down) and body FRD (x forward along arm 1, y right, z down), as source
001 does. The mission frame is met in exactly one place, :mod:`sitl.octocopter.vehicle`, through
:func:`roost.frames.mission_to_ned`: x, y and the heading ψ are shared by both frames, only z flips.

One module per concept: ``params`` (scenario block and defaults), ``allocation`` (rotor geometry,
allocation matrix and its saturation-aware inverse), ``so3`` (plain-float vector, rotation and
quaternion helpers), ``rigidbody`` (equations of motion, RK4 on SO(3)), ``rotors`` (motor lag),
``aero`` (ground and ceiling effect), ``controllers/`` (one interface, three attitude laws),
``wrench`` (momentum-based external-wrench observer), ``vehicle`` (the 1 kHz onboard loop the drone
SITL steps), ``trajectories``/``sim`` (offline runs), ``demo`` (`roost wrench-demo`).
"""
