"""`roost ...`: parse, call, print (README, docs/protocol.md).

Each subcommand's arguments are declared here; its work lives in the module named in ``_HANDLERS``
and is imported only when that command runs, so `roost history` never pays for Zenoh or matplotlib.
Input errors (:class:`roost.errors.InputError`) become one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata
import os
import sys

from roost.errors import InputError

# command -> "module:function"; the function takes the parsed namespace and returns an exit status.
_HANDLERS = {
    "up": "harness.launch:cmd_up",
    "history": "harness.commands:cmd_history",
    "estimate": "harness.commands:cmd_estimate",
    "montecarlo": "harness.commands:cmd_montecarlo",
    "campaign": "harness.campaign:cmd_campaign",
    "report": "harness.report:cmd_report",
    "init-run": "harness.record:cmd_init_run",
    "record": "harness.record:cmd_record",
    "health": "harness.health:cmd_health",
    "scenario-doc": "harness.scenario_doc:cmd_scenario_doc",
    "scenario-schema": "harness.scenario_doc:cmd_scenario_schema",
    "monitor": "gcs.monitor:cmd_monitor",
    "web": "gcs.web:cmd_web",
    "foxglove": "gcs.foxglove_live:cmd_foxglove",
    "plot": "gcs.plots:cmd_plot",
    "wrench-demo": "sitl.octocopter.demo:cmd_wrench_demo",
}



def _viewer_options(p, port: int, rate: float, rate_help: str) -> None:
    """The options of a live viewer (`roost web`, `roost foxglove`), checked by gcs.web.check_viewer_options."""
    p.add_argument("--run", default="*", help="run name to attach to (default: any)")
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=port, help=f"TCP port (default {port}; 0: a free one, printed)")
    p.add_argument("--rate", type=float, default=rate, help=f"{rate_help} (default {rate:g})")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")
    p.add_argument("--lifeline", type=int, help=argparse.SUPPRESS)   # set by the roost up that started it

def _version() -> str:
    try:
        return importlib.metadata.version("roost")
    except importlib.metadata.PackageNotFoundError:   # run from a checkout that was never installed
        return "unknown"


def _speedup(text: str) -> float:
    if text == "max":
        return float("inf")
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or 'max', got {text!r}") from None
    if not value > 0 or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be > 0 or 'max', got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _engine_options(p: argparse.ArgumentParser, jobs_default: str) -> None:
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on this Dask cluster (tcp://host:8786); default: on this machine")
    p.add_argument("--jobs", type=_positive_int, help=f"local worker processes (default: {jobs_default})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="roost", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"roost {_version()}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("up", help="run a scenario as separate processes over MAVLink/UDP and Zenoh")
    p.add_argument("scenario")
    p.add_argument("--speedup", type=_speedup, default=None, metavar="N|max",
                   help="sim seconds per wall second, or 'max' for lockstep as fast as possible (default; "
                        "with --realtime the default is 1)")
    p.add_argument("--summary", metavar="FILE", help="write the summary JSON here")
    p.add_argument("--run-dir", metavar="DIR", help="run directory (default runs/<scenario>-<timestamp>/)")
    p.add_argument("--seed", type=int, help="override the scenario's seed")
    p.add_argument("--monitor", action="store_true", help="open the live monitor too")
    p.add_argument("--web", type=int, nargs="?", const=8765, metavar="PORT",
                   help="serve the live web page on 127.0.0.1:PORT too (default 8765; 0: a free port)")
    p.add_argument("--foxglove", type=int, nargs="?", const=8766, metavar="PORT",
                   help="serve the run to Foxglove on ws://127.0.0.1:PORT too (default 8766; 0: a free port)")
    p.add_argument("--viewer-rate", type=float, metavar="R",
                   help="--web's frames and --foxglove's messages per topic per wall second (default: theirs)")
    p.add_argument("--link-faults", metavar="FAULTS", help="inject loss/duplication/reordering/delay on links")
    p.add_argument("--zenoh", metavar="ENDPOINT", help="router endpoint (env ROOST_ZENOH; defaults: README)")
    for flag, what in (("--guidance-udp", "the guidance service listens for the aircraft"),
                       ("--drone-udp", "the drone SITL listens for the guidance service"),
                       ("--gcs-udp", "both vehicles send ground-station traffic")):
        env = "ROOST_" + flag[2:].replace("-", "_").upper()
        p.add_argument(flag, metavar="HOST:PORT", help=f"where {what} (env {env}; defaults: README)")
    p.add_argument("--realtime", action="store_true",
                   help="free-running: no lockstep, the drone paced by the wall clock x --speedup (default 1)")
    p.add_argument("--without", action="append", choices=["guidance"], metavar="guidance",
                   help="with --realtime: do not start the guidance service; the offboard port is yours")
    p.add_argument("--insecure", action="store_true",
                   help="no signing key: the drone link is unsigned (for tools that cannot sign); anyone can fly it")
    p.add_argument("--free-ports", action="store_true",
                   help="give every link not named above a free port (runs and tests that coexist)")

    p = sub.add_parser("init-run", help="prepare a run by hand (`record --key-dir` does it under docker-compose): "
                                        "fresh keys, a clean run directory")
    p.add_argument("scenario", nargs="?", help="scenario file (env ROOST_SCENARIO)")
    p.add_argument("--run-dir", required=True, metavar="DIR")
    p.add_argument("--key-dir", metavar="DIR",
                   help="write fresh keys to DIR/signing.key and DIR/fleet.key, and the bus credentials to DIR/bus/ (mode 0600)")
    p.add_argument("--run", help="run name the bus's access control is for (env ROOST_RUN; default any run)")

    p = sub.add_parser("record", help="attach to a running scenario: telemetry, verdict, summary.json")
    p.add_argument("scenario", nargs="?", help="scenario file (env ROOST_SCENARIO)")
    p.add_argument("--run-dir", required=True, metavar="DIR")
    p.add_argument("--seed", type=int, help="the run's seed (env ROOST_SEED; default the scenario's)")
    p.add_argument("--run", help="run name of the Zenoh keys (env ROOST_RUN; default the scenario's name)")
    p.add_argument("--zenoh", metavar="ENDPOINT", help="router endpoint (env ROOST_ZENOH)")
    p.add_argument("--timeout", type=float, metavar="S", help="wall seconds to wait for the verdict (default: no limit)")
    p.add_argument("--key-dir", metavar="DIR",
                   help="first prepare the run as init-run does: fresh keys in DIR, a clean run directory")
    p.add_argument("--ready", metavar="FILE", help="write FILE once recording (the container's healthcheck)")

    p = sub.add_parser("health", help="container healthcheck: exit 0 when every condition holds")
    p.add_argument("--udp", type=int, action="append", default=[], metavar="PORT", help="a socket is bound to UDP PORT")
    p.add_argument("--file", action="append", default=[], metavar="PATH", help="PATH exists")

    p = sub.add_parser("scenario-doc", help="docs/scenario.md from the scenario keys' declaration")
    p.add_argument("--out", metavar="FILE", help="write it here (default: stdout)")
    p.add_argument("--check", action="store_true", help="exit 1 if docs/scenario.md differs from it")

    p = sub.add_parser("scenario-schema", help="the scenario file's JSON Schema, for editors, from the keys' declaration")
    p.add_argument("--out", metavar="FILE", help="write it here (default: stdout)")

    p = sub.add_parser("history", help="write the noisy history the aircraft will broadcast")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", required=True, metavar="FILE.csv")
    p.add_argument("--seed", type=int, help="override the scenario's seed")

    p = sub.add_parser("estimate", help="estimate the aircraft's loiter and its covariance from history CSVs")
    p.add_argument("files", nargs="+", metavar="FILE.csv")
    p.add_argument("--noise-std", required=True, metavar="SX,SY,SZ,SPSI[,SVX,SVY,SVZ]",
                   help="noise std of the broadcast channels; the velocity's only with vx,vy,vz columns")
    p.add_argument("--model", choices=("auto", "circle", "drift", "orbit", "schedule"), default="auto",
                   help="loiter model (default auto: fit all, keep the smallest BIC; docs/wind.md)")
    p.add_argument("--at", metavar="T[,T...]", help="also predict the position and its covariance at these times (s)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("montecarlo", help="the estimator over N fresh histories against the CRLB")
    p.add_argument("scenario")
    p.add_argument("--runs", type=_positive_int, default=1000)
    p.add_argument("--model", choices=("circle", "drift", "orbit"),
                   help="the model fitted (default the scenario's aircraft.model)")
    p.add_argument("--select", action="store_true", help="also count the automatic model choice per history")
    p.add_argument("--json", action="store_true")
    _engine_options(p, jobs_default="1")

    p = sub.add_parser("campaign", help="the closed loop in-process over N seeds, optionally over a grid")
    p.add_argument("scenario", nargs="?", help="scenario file (not with --resume)")
    p.add_argument("--runs", type=_positive_int, help="seeds per grid point (default 100)")
    p.add_argument("--set", dest="sets", action="append", metavar="KEY=V1,V2,...",
                   help="sweep a dotted scenario key over values (repeatable: the grid of all combinations)")
    p.add_argument("--out", metavar="DIR", help="campaign directory (default runs/campaign-<scenario>-<time>/)")
    p.add_argument("--resume", metavar="DIR", help="complete the campaign in DIR (killed or interrupted)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    _engine_options(p, jobs_default="one per CPU")

    p = sub.add_parser("report", help="regenerate the problem-set report (tables and figures)")
    p.add_argument("--out", default="docs/report", metavar="DIR")
    p.add_argument("--runs", type=_positive_int, default=2000, help="Monte Carlo runs per table")

    p = sub.add_parser("monitor", help="live ground-station monitor of a running scenario")
    p.add_argument("--zenoh", metavar="ENDPOINT", default=os.environ.get("ROOST_ZENOH") or "tcp/127.0.0.1:7447",
                   help="router endpoint (env ROOST_ZENOH, default tcp/127.0.0.1:7447)")
    p.add_argument("--run", default="*", help="run name to attach to (default: any)")
    p.add_argument("--plain", action="store_true", help="plain text even on a terminal")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")
    p.add_argument("--lifeline", type=int, help=argparse.SUPPRESS)   # set by `roost up --monitor`

    p = sub.add_parser("web", help="the ground station's page in a browser: a live run, run and campaign directories")
    p.add_argument("dirs", nargs="*", metavar="DIR", help="run or campaign directories to open (replay)")
    p.add_argument("--zenoh", metavar="ENDPOINT",
                   help="attach live to this router (default tcp/127.0.0.1:7447; without DIRs only)")
    _viewer_options(p, port=8765, rate=2.0, rate_help="live frames per wall second to each page, at most (a run too fast to follow: one per wall s)")   # --lifeline: roost up --web

    p = sub.add_parser("foxglove", help="serve a live run to Foxglove (WebSocket, typed channels)")
    p.add_argument("scenario", help="the run's scenario file (its origin places the map's fixes)")
    p.add_argument("--zenoh", metavar="ENDPOINT", default="tcp/127.0.0.1:7447")
    _viewer_options(p, port=8766, rate=10.0, rate_help="messages per topic per wall second")   # --lifeline: roost up --foxglove

    p = sub.add_parser("plot", help="figures from a recorded run directory or a campaign directory")
    p.add_argument("run_dir")
    p.add_argument("--out", metavar="DIR", help="where to write the figures (default: RUN_DIR/plots)")

    p = sub.add_parser("wrench-demo", help="the octocopter's momentum-based wrench estimator experiment")
    p.add_argument("--order", type=_positive_int, default=1, help="estimator order r")
    p.add_argument("--c0", type=float, default=10.0, help="pole c0 of (c0/(s+c0))^r")
    p.add_argument("--json", action="store_true")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    module, func = _HANDLERS[args.command].split(":")
    try:
        handler = getattr(importlib.import_module(module), func)
        return int(handler(args) or 0)
    except InputError as exc:
        print(f"roost {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
