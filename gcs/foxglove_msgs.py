"""A web snapshot (gcs.web_state.now) as Foxglove's typed messages, for its Map and 3D panels.

Topics (the same live, `roost foxglove`, and in telemetry.mcap beside the JSON channels):

| topic               | schema                   | what                                                           |
|---------------------|--------------------------|----------------------------------------------------------------|
| /aircraft/truth     | foxglove.LocationFix     | the aircraft, judge's truth (no covariance)                    |
| /aircraft/predicted | foxglove.LocationFix     | the fit's prediction of the aircraft now, covariance G P Gᵀ    |
| /drone/truth        | foxglove.LocationFix     | the drone, truth                                               |
| /drone/estimate     | foxglove.LocationFix     | the drone filter's position, covariance P_r                    |
| /pad/predicted      | foxglove.LocationFix     | the predicted pad, covariance of the prediction at touchdown  |
| /tf                 | foxglove.FrameTransforms | enu → aircraft (its yaw), enu → drone, enu → drone_estimate    |
| /scene              | foxglove.SceneUpdate     | predicted path, 1σ ellipsoids along it, the pad with its miss σ |

Foxglove's 3D panel is right-handed; the mission frame (x north, y east, z up) is not, so the local
frame here is ``enu`` at the mission origin: (east, north, up) = (y, x, z). LocationFix covariances
are in ENU too (its convention), m², row-major. Message timestamps are sim time.
"""

from __future__ import annotations

import math

from roost.frames import LocalFrame

FRAME = "enu"
_ENU = (1, 0, 2)     # mission index of east, north, up
LOCATION_TOPICS = ("/aircraft/truth", "/aircraft/predicted", "/drone/truth", "/drone/estimate", "/pad/predicted")
TOPICS = LOCATION_TOPICS + ("/tf", "/scene")


def enu(p) -> tuple[float, float, float]:
    return float(p[1]), float(p[0]), float(p[2])


def enu_cov(c) -> list[float]:
    return [float(c[i][j]) for i in _ENU for j in _ENU]


def _stamp(t: float):
    from foxglove.messages import Timestamp
    t = max(0.0, float(t))
    sec = int(t)
    return Timestamp(sec, min(int(round((t - sec) * 1e9)), 999_999_999))


def _yaw(angle: float):
    """The quaternion of a rotation by ``angle`` about up (ENU: counter-clockwise from east)."""
    from foxglove.messages import Quaternion
    return Quaternion(x=0.0, y=0.0, z=math.sin(angle / 2), w=math.cos(angle / 2))


def _fix(frame: LocalFrame, t: float, position, cov=None, heading: float | None = None, color=None):
    from foxglove.messages import LocationFix, LocationFixPositionCovarianceType as Cov
    lat, lon, alt = frame.mission_to_geodetic(position)
    kw = {} if cov is None else {"position_covariance": enu_cov(cov), "position_covariance_type": Cov.Known}
    if heading is not None:
        kw["heading"] = heading
    return LocationFix(timestamp=_stamp(t), frame_id=FRAME, latitude=lat, longitude=lon, altitude=alt,
                       color=color, **kw)


def _rgba(hex_color: str, a: float = 1.0):
    from foxglove.messages import Color
    r, g, b = (int(hex_color[i:i + 2], 16) / 255 for i in (1, 3, 5))
    return Color(r=r, g=g, b=b, a=a)


def locations(f: dict, frame: LocalFrame) -> dict:
    """topic → LocationFix for what the snapshot has."""
    out = {}
    t = f.get("t") or 0.0
    a, d, n = f.get("aircraft"), f.get("drone"), f.get("nav")
    if a:
        psi = f.get("aircraft_psi")
        out["/aircraft/truth"] = _fix(frame, a["t"], a["position"], color=_rgba("#6b6f76"),
                                      heading=None if psi is None else math.degrees(psi) % 360.0)
    if f.get("aircraft_predicted"):
        p = f["aircraft_predicted"]
        out["/aircraft/predicted"] = _fix(frame, p["t"], p["position"], p["cov"], color=_rgba("#2b6cb0"))
    if d:
        out["/drone/truth"] = _fix(frame, d["t"], d["position"], color=_rgba("#1a7f37"))
    if n and f.get("nav_cov"):
        out["/drone/estimate"] = _fix(frame, n["t"], n["position"], f["nav_cov"], color=_rgba("#0b4f2a"))
    if f.get("pad") and f.get("pad_predicted"):
        out["/pad/predicted"] = _fix(frame, t, f["pad"], f["pad_predicted"]["cov"], color=_rgba("#c62828"))
    return out


def transforms(f: dict):
    """FrameTransforms enu → aircraft, drone, drone_estimate (None before any vehicle is heard)."""
    from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3
    out = []
    for child, v, yaw in (("aircraft", f.get("aircraft"), f.get("aircraft_psi")), ("drone", f.get("drone"), None),
                          ("drone_estimate", f.get("nav"), None)):
        if not v:
            continue
        rot = _yaw(math.pi / 2 - yaw) if yaw is not None else Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        out.append(FrameTransform(timestamp=_stamp(v["t"]), parent_frame_id=FRAME, child_frame_id=child,
                                  translation=Vector3(**dict(zip("xyz", enu(v["position"])))), rotation=rot))
    return FrameTransforms(transforms=out) if out else None


def scene(f: dict):
    """SceneUpdate: the predicted path, its 1σ ellipsoids (axes: the horizontal ellipse and σ_z), the
    pad as a disc of the predicted miss σ (None before the fit)."""
    from foxglove.messages import (LinePrimitive, Point3, Pose, SceneEntity, SceneUpdate, SpherePrimitive,
                                   Vector3)
    pred = f.get("prediction") or []
    if not pred:
        return None
    stamp = _stamp(f.get("t") or 0.0)
    path = LinePrimitive(thickness=2.0, scale_invariant=True, color=_rgba("#2b6cb0"),
                         points=[Point3(**dict(zip("xyz", enu(r[1:4])))) for r in pred])
    ellipsoids = []
    for r in pred[::2]:
        _t, x, y, z, a, b, theta, sz = r
        # θ is the major axis from north towards east; in ENU that is π/2 − θ from east
        ellipsoids.append(SpherePrimitive(
            pose=Pose(position=Vector3(**dict(zip("xyz", enu((x, y, z))))), orientation=_yaw(math.pi / 2 - theta)),
            size=Vector3(x=2 * a, y=2 * b, z=2 * sz), color=_rgba("#2b6cb0", 0.25)))
    entities = [SceneEntity(timestamp=stamp, frame_id=FRAME, id="predicted_path", lines=[path], spheres=ellipsoids)]
    if f.get("pad"):
        s = f.get("predicted_miss_sigma") or 0.5
        entities.append(SceneEntity(timestamp=stamp, frame_id=FRAME, id="pad", spheres=[SpherePrimitive(
            pose=Pose(position=Vector3(**dict(zip("xyz", enu(f["pad"]))))), size=Vector3(x=2 * s, y=2 * s, z=0.3),
            color=_rgba("#c62828", 0.5))]))
    return SceneUpdate(entities=entities)


def frames(records, frame: LocalFrame, step: float = 0.1):
    """(wall, t, messages) every ``step`` s of sim time (the clock's) of a recording, ``records``
    ((key, payload, wall) in recorded order) folded by the web page's state; nothing without
    foxglove-sdk (the JSON channels hold everything anyway)."""
    try:
        import foxglove  # noqa: F401
    except ImportError:
        return
    from gcs import web_state
    state, cache = web_state.live_state(), {}
    next_t = 0.0
    for key, payload, wall in records:
        state.update(key, payload, wall)
        t = payload.get("t")
        if key.endswith("/clock") and isinstance(t, (int, float)) and t >= next_t:
            next_t = t + step
            yield wall, float(t), messages(web_state.now(state.view(wall), cache), frame)


def messages(f: dict, frame: LocalFrame) -> list[tuple[str, object]]:
    """(topic, message) for every topic the snapshot fills."""
    out = list(locations(f, frame).items())
    tf, sc = transforms(f), scene(f)
    if tf is not None:
        out.append(("/tf", tf))
    if sc is not None:
        out.append(("/scene", sc))
    return out
