"""`roost foxglove SCENARIO`: a run served live to Foxglove (its WebSocket protocol, by foxglove-sdk)
on 127.0.0.1, with the typed channels of gcs.foxglove_msgs.

It attaches over Zenoh like the web page (gcs.web's Feed: the Zenoh callback only queues) and,
every 1/``--rate`` wall s, folds the queue and logs one message per topic. The SDK holds a bounded
backlog per client and drops the oldest messages to a slow one, so a viewer cannot slow the run.
The scenario gives the origin of the geodetic LocationFixes.
"""

from __future__ import annotations

import math
import signal
import threading
import time

from roost.errors import InputError


def _terminate(signum, frame):
    raise SystemExit(128 + signum)


def channels():
    """topic → a foxglove-sdk channel of its schema."""
    from foxglove.channels import FrameTransformsChannel, LocationFixChannel, SceneUpdateChannel

    from gcs.foxglove_msgs import LOCATION_TOPICS
    out = {t: LocationFixChannel(t) for t in LOCATION_TOPICS}
    out["/tf"] = FrameTransformsChannel("/tf")
    out["/scene"] = SceneUpdateChannel("/scene")
    return out


def cmd_foxglove(args) -> int:
    try:
        import foxglove
    except ImportError:
        raise InputError("needs foxglove-sdk: pip install 'roost[web]'") from None
    from gcs import foxglove_msgs, web_state
    from gcs.web import Feed, check_viewer_options, start_attach, yield_to_the_run
    from roost import scenario
    from roost.frames import local_frame
    from roost.proc import start_lifeline
    check_viewer_options(args)
    frame = local_frame(scenario.load(args.scenario).origin)
    yield_to_the_run()
    start_lifeline(getattr(args, "lifeline", None))
    signal.signal(signal.SIGTERM, _terminate)
    foxglove.set_log_level("WARN")
    feed = Feed(serialise=False)
    stop = threading.Event()
    start_attach(args.zenoh, args.run, feed, stop, "roost foxglove")   # subscribed before it listens
    chans = channels()                 # advertised to a client from its first connection
    try:
        server = foxglove.start_server(name="roost", host=args.host, port=args.port)
    except Exception as exc:   # the SDK's own error type: a taken port
        stop.set()
        raise InputError(f"--port {args.port}: cannot listen on {args.host}: {exc}") from None
    print(f"roost foxglove: ws://{args.host}:{server.port}/", flush=True)
    end = math.inf if args.duration is None else time.monotonic() + args.duration
    try:
        while time.monotonic() < end:
            if feed.fold():
                f = web_state.now(feed.state.view(time.time()), feed.cache)
                if f["run"] is not None:
                    now = time.time_ns()
                    for topic, msg in foxglove_msgs.messages(f, frame):
                        chans[topic].log(msg, log_time=now)
            time.sleep(1.0 / args.rate)
    finally:
        stop.set()
        server.stop()
    return 0
