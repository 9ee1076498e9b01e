"""The web page, as a person would use it: headless Chromium on a live `roost up --web`, on a run
directory (replay with the time slider), on a campaign directory. Values on the page are read from
its data-* attributes and compared with the test's own Zenoh subscriber or the recorded files."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import urllib.error
import urllib.request

import pytest

from gcs import web_state
from harness import campaign
from roost import scenario, udp
from roost.errors import InputError
from tests.browser_support import chromium, data, wait_for, wait_http
from tests.support import SCENARIOS, roost_cmd
from tests.sitl_support import SITL_SCENARIOS, RoostUp, free_env, pids_with, zenoh_watch

SHORT = SITL_SCENARIOS / "sitl_short.yaml"     # comms loss at 30 s, battery low at 35 s, ~55 s of sim
SCENARIO1 = SCENARIOS / "scenario1.yaml"   # comms loss at 130 s, touchdown near 161 s: 81 s at --speedup 2
BUS = ("clock", "truth/drone", "truth/aircraft", "guidance/nav", "guidance/plan", "events")


def _url(line: str, prefix: str) -> str:
    assert line.startswith(prefix), line
    return line.split()[-1]


def _matches(sample_of, v: dict, name: str, key: str) -> bool:
    """The page's {name}T/X/Y/Z equal, exactly, the bus sample of that time (None: not received yet)."""
    t = float(v[name + "T"])
    p = sample_of.get(t)
    if p is None:
        return None
    return [float(v[name + c]) for c in "XYZ"] == list(p[key][:3])


def _num(v: dict, name: str) -> float | None:
    """A number the page wrote in data-*, None where it wrote nothing (null)."""
    return float(v[name]) if v.get(name) else None


def _plan_matches(plan_of: dict, v: dict) -> bool | None:
    """The page's phase and predicted miss σ are those of the bus's guidance/plan sample of the time the
    page says they come from (None: not received yet)."""
    p = plan_of.get(_num(v, "planT"))
    if p is None:
        return None
    return (p["phase"], p["predicted_miss_sigma"]) == (v["phase"], _num(v, "predictedMissSigma"))


def test_live_page_shows_the_bus_values_the_widening_prediction_and_the_verdict(tmp_path):
    """`roost up scenarios/scenario1.yaml --speedup 2 --web`, as a user would start it: mostly idle waits
    at twice real time, so its 81 s of wall cost the suite little CPU."""
    env = free_env()
    with RoostUp(tmp_path, SCENARIO1, "--web", "0", "--speedup", "2", env=env) as up, chromium() as browser:
        url = _url(up.proc.stdout.readline().strip(), "roost up: web page at")
        watch, seen = zenoh_watch(env["ROOST_ZENOH"], up.run, BUS, credentials=up.run_dir / "bus")
        try:   # closed on a failure too: an open Zenoh session keeps the interpreter from exiting
            assert wait_http(url), f"nothing answers at {url}"
            browser.get(url)
            # After comms loss the page draws the fitted loiter's prediction with its σ ellipses.
            shown = wait_for(lambda: (v := data(browser)).get("predictionN") not in (None, "", "0") and v, 120)
            assert shown, "no predicted path on the page within 120 s"
            # the band widens ahead: 0.93 m at the last broadcast to 1.44 m past the touchdown (seed 1)
            assert float(shown["sigmaLast"]) > 1.3 * float(shown["sigmaFirst"]) > 0
            assert float(shown["tCommsLost"]) >= 130.0
            # the tracks are drawn: both vehicles' truth, the filter's estimate, the broadcasts received
            assert all(int(shown[k + "N"]) > 10 for k in ("aircraft", "drone", "nav", "history")), shown
            lags, equal, phases = [], [], set()
            for _ in range(30):
                v = data(browser)
                latest = max(p["t"] for p in list(seen["clock"]))
                lags.append(latest - float(v["t"]))
                drone = {p["t"]: p for p in list(seen["truth/drone"])}
                aircraft = {p["t"]: p for p in list(seen["truth/aircraft"])}
                nav = {p["t"]: p for p in list(seen["guidance/nav"])}
                plan = {p["t"]: p for p in list(seen["guidance/plan"])}
                equal.append((_matches(drone, v, "drone", "position"), _matches(aircraft, v, "aircraft", "position"),
                              _matches(nav, v, "nav", "x"),
                              nav.get(float(v["navT"]), {}).get("position_sigma") == float(v["navSigma"]),
                              _plan_matches(plan, v)))
                phases.add(v["phase"])
                if v.get("phase") not in ("hold", "rendezvous", "descent"):
                    break
                wait_for(lambda: False, 0.3)
            browser.save_screenshot(str(tmp_path / "live_mid_run.png"))
            assert min(lags) < 1.0, f"the page's sim time lagged the bus by {min(lags):.2f} s at best"
            compared = [e for e in equal if None not in e]
            assert compared and all(all(e) for e in compared), equal
            outcome = wait_for(lambda: browser.find_element("id", "verdict").get_attribute("data-outcome"), 120)
            shown, last = data(browser, "verdict"), data(browser)
            browser.save_screenshot(str(tmp_path / "live_verdict.png"))
            rc, out, err = up.wait(120)
            said = [e for e in list(seen["events"]) if e.get("name") == "verdict"]
            final_phase = _plan_matches({p["t"]: p for p in list(seen["guidance/plan"])}, last)
        finally:
            watch.close()
    assert rc == 0, err
    assert outcome == up.summary["outcome"] == "landed"
    # the verdict on the page is the one the bus carried, to the digit
    assert len(said) == 1 and (shown["outcome"], float(shown["t"]), float(shown["missDistance"])) == \
        (said[0]["outcome"], said[0]["t"], said[0]["miss_distance"]), (shown, said)
    assert final_phase, (last.get("phase"), last.get("planT"))
    print(f"compared {len(compared)} frames with the bus, phases on the page {sorted(phases)}")


def _serve(*args: str, port: int = 0) -> subprocess.Popen:
    return subprocess.Popen(roost_cmd() + ["web", *args, "--port", str(port), "--duration", "120"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_a_page_left_open_shows_the_next_roost_up_on_its_port(tmp_path):
    """Open the page, stop its server, start `roost up --web` on the same port: the page, never
    reloaded, says the server has gone, then shows the new run to its verdict."""
    port = udp.free_port(kind=socket.SOCK_STREAM)
    first = _serve("--zenoh", f"tcp/127.0.0.1:{udp.free_port(kind=1)}", port=port)   # a router nobody runs
    with chromium() as browser:
        try:
            url = _url(first.stdout.readline().strip(), "roost web:")
            assert wait_http(url), f"nothing answers at {url}"
            browser.get(url)
            assert wait_for(lambda: browser.find_element("id", "conn").text == "live: waiting for a run", 30)
        finally:
            first.terminate()
            first.wait(30)
        assert wait_for(lambda: "retrying" in browser.find_element("id", "conn").text, 30)
        with RoostUp(tmp_path, SHORT, "--web", str(port), "--speedup", "max") as up:
            outcome = wait_for(lambda: browser.find_element("id", "verdict").get_attribute("data-outcome"), 180)
            shown = data(browser)
            browser.save_screenshot(str(tmp_path / "next_run_verdict.png"))
            rc, _, err = up.wait(120)
    assert rc == 0, err
    assert outcome == up.summary["outcome"] == "landed"
    assert shown["run"] == up.run and int(shown["droneN"]) > 10


def test_the_page_server_listens_before_the_run_starts_and_sees_it_from_its_first_sample(tmp_path):
    """`roost up --web` prints the page's address once its server listens, before the lockstep
    starts: a client connecting at once gets in on its first attempt, is sent the empty frame of a run
    not yet heard from, and then the drone's track from the run's first recorded sample."""
    import asyncio

    import aiohttp

    async def read(url: str) -> list[dict]:
        async with aiohttp.ClientSession() as session:   # one attempt: no retry
            async with session.ws_connect(url + "ws", max_msg_size=0) as ws:
                return [json.loads(msg.data) async for msg in ws]

    with RoostUp(tmp_path, SHORT, "--web", "0", "--speedup", "max") as up:
        url = _url(up.proc.stdout.readline().strip(), "roost up: web page at")
        frames = asyncio.run(read(url))   # until the server stops with the run
        rc, _, err = up.wait(120)
    assert rc == 0, err
    assert frames[0]["run"] is None, frames[0]
    ours = [f for f in frames if f["run"] == up.run]
    # the run's first frame carries its tracks whole, the later ones the rows since (the page appends them)
    assert ours[0]["full"] and not any(f["full"] for f in ours[1:]) and ours[-1]["verdict"]["outcome"] == "landed"
    drone = [row for f in ours for row in f["tracks"].get("drone", [])]
    assert [r[0] for r in drone] == sorted({r[0] for r in drone})   # each row sent once, in time order
    recorded = [json.loads(line)["payload"] for line in (up.run_dir / "telemetry.jsonl").read_text().splitlines()
                if json.loads(line)["key"].endswith("/truth/drone")]
    first = drone[0]
    assert first[0] == pytest.approx(recorded[0]["t"], abs=1e-3)
    assert first[1:4] == pytest.approx(recorded[0]["position"], abs=0.01)   # the frame's rows are rounded


def test_a_taken_web_port_is_one_line_and_exit_2_before_the_run_starts(tmp_path):
    env = free_env()
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = subprocess.run(roost_cmd() + ["up", str(SHORT), "--run-dir", str(tmp_path / "r"), "--web", str(port)],
                             capture_output=True, text=True, timeout=120, env=env)
    err = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(err) == 1, res.stderr
    assert err[0].startswith(f"roost up: error: --web {port}: the web server did not start:") and "listen" in err[0]
    assert not (tmp_path / "r" / "drone.log").exists()   # no vehicle was started
    assert pids_with(env["ROOST_RUN"]) == []


def test_a_bad_viewer_rate_is_one_line_and_exit_2_naming_it(tmp_path):
    env = free_env()
    res = subprocess.run(roost_cmd() + ["up", str(SHORT), "--run-dir", str(tmp_path / "r"), "--web", "0",
                                        "--viewer-rate", "0"], capture_output=True, text=True, timeout=60, env=env)
    assert res.returncode == 2 and "--viewer-rate" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert pids_with(env["ROOST_RUN"]) == []


def test_replay_of_a_run_directory_with_the_time_slider(tmp_path):
    env = free_env()
    with RoostUp(tmp_path, SHORT, env=env) as up:
        rc, _, err = up.wait(180)
    assert rc == 0, err
    telemetry = [json.loads(line) for line in (up.run_dir / "telemetry.jsonl").read_text().splitlines()]
    drone = {r["payload"]["t"]: r["payload"] for r in telemetry if r["key"].endswith("/truth/drone")}
    # The replay reads telemetry.mcap; without it (an older run directory) telemetry.jsonl, to the same frames.
    from_mcap = web_state.replay(up.run_dir)
    older = tmp_path / "older"
    shutil.copytree(up.run_dir, older, ignore=shutil.ignore_patterns("telemetry.mcap"))
    from_jsonl = web_state.replay(older)
    assert (from_mcap["telemetry"], from_jsonl["telemetry"]) == ("telemetry.mcap", "telemetry.jsonl")
    assert len(from_mcap["frames"]) > 50
    assert from_mcap["frames"] == from_jsonl["frames"] and from_mcap["tracks"] == from_jsonl["tracks"]
    # A run directory whose MCAP is cut short: one line naming the file, from the server as from the function.
    # Beside its JSONL (a run whose recorder was killed) the JSONL is read, and the name says why.
    killed = tmp_path / "killed"
    shutil.copytree(older, killed)
    mcap = (up.run_dir / "telemetry.mcap").read_bytes()
    (killed / "telemetry.mcap").write_bytes(mcap[:len(mcap) // 2])
    from_killed = web_state.replay(killed)
    assert from_killed["telemetry"].startswith("telemetry.jsonl (") and "not a complete MCAP" in from_killed["telemetry"]
    assert from_killed["frames"] == from_jsonl["frames"]
    damaged = tmp_path / "damaged"
    shutil.copytree(killed, damaged, ignore=shutil.ignore_patterns("telemetry.jsonl"))
    with pytest.raises(InputError, match="telemetry.mcap: not a complete MCAP file"):
        web_state.replay(damaged)
    server = _serve(str(up.run_dir), str(damaged))
    try:
        url = _url(server.stdout.readline().strip(), "roost web:")
        # read-only: nothing but GET
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(urllib.request.Request(url + "api/dir/0", method="POST"), timeout=10)
        assert exc.value.code == 405
        with pytest.raises(urllib.error.HTTPError) as exc:
            urllib.request.urlopen(url + "api/dir/1", timeout=60)
        error = json.loads(exc.value.read())["error"]
        assert exc.value.code == 422 and "damaged/telemetry.mcap: not a complete MCAP" in error
        assert len(error.splitlines()) == 1
        with chromium() as browser:
            browser.get(url)
            end = wait_for(lambda: (v := data(browser)).get("t") and v, 60)
            assert end, "the replay did not load"
            outcome = browser.find_element("id", "verdict").get_attribute("data-outcome")
            assert outcome == up.summary["outcome"] == "landed"
            assert [float(end["drone" + c]) for c in "XYZ"] == drone[float(end["droneT"])]["position"]
            browser.save_screenshot(str(tmp_path / "replay_end.png"))
            browser.execute_script("const s = document.getElementById('slider');"
                                   "s.value = String(Math.floor(s.max / 2)); s.oninput();")
            mid = data(browser)
            browser.save_screenshot(str(tmp_path / "replay_middle.png"))
            browser.get(url + "?open=1")     # the damaged one: the page says why, in one line
            assert wait_for(lambda: browser.find_element("id", "conn").text == error, 60)
            browser.save_screenshot(str(tmp_path / "replay_damaged.png"))
    finally:
        server.kill()
        server.wait()
    t_mid = float(mid["t"])
    assert 0 < t_mid < float(end["t"])
    assert int(mid["droneN"]) < int(end["droneN"])
    assert [float(mid["drone" + c]) for c in "XYZ"] == drone[float(mid["droneT"])]["position"]
    received = {row[0] for r in telemetry if r["key"].endswith("/guidance/history") for row in r["payload"]["samples"]}
    assert int(end["historyN"]) == len(received) > 0


def test_campaign_directory_shows_the_landed_fraction_per_point(tmp_path):
    d = tmp_path / "campaign"
    plan = campaign.Plan.build(str(SHORT), scenario.read_raw(SHORT), 2, ["mission.t_battery_low=35,40"])
    campaign.create(plan, d)
    campaign.execute(plan, d, workers=1, show_progress=False)
    summary = json.loads((d / "summary.json").read_text())
    server = _serve(str(d))
    try:
        url = _url(server.stdout.readline().strip(), "roost web:")
        with chromium() as browser:
            browser.get(url)
            assert wait_for(lambda: data(browser, "campaign-view").get("points"), 60)
            view = data(browser, "campaign-view")
            rows = browser.find_elements("css selector", "#c-points tr[data-landed-fraction]")
            shown = [float(r.get_attribute("data-landed-fraction")) for r in rows]
            browser.save_screenshot(str(tmp_path / "campaign.png"))
    finally:
        server.kill()
        server.wait()
    assert shown == [p["landed_fraction"] for p in summary["points"]]
    assert int(view["points"]) == 2
    contact = sum(1 for line in (d / "results.jsonl").read_text().splitlines()
                  if json.loads(line).get("miss_distance") is not None)
    assert int(view["runs"]) == contact


def test_a_stuck_client_neither_stops_the_run_nor_the_other_pages(tmp_path):
    """One WebSocket client that never reads (its socket fills, its sends block) beside one that reads:
    the reader keeps getting newer frames, and the run lands."""
    import asyncio
    import socket

    import aiohttp

    env = free_env()
    with RoostUp(tmp_path, SHORT, "--web", "0", "--speedup", "2", env=env) as up:
        url = _url(up.proc.stdout.readline().strip(), "roost up: web page at")
        assert wait_http(url), f"nothing answers at {url}"
        host, port = url.split("//")[1].strip("/").split(":")
        stuck = socket.create_connection((host, int(port)))
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.sendall(b"GET /ws HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                      b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n")

        async def read_frames() -> list[float]:
            ts = []
            async with aiohttp.ClientSession() as s, s.ws_connect(url + "ws", max_msg_size=0) as ws:
                async for msg in ws:
                    f = json.loads(msg.data)
                    if f.get("t") is not None:
                        ts.append(f["t"])
                    if f.get("verdict"):
                        break
            return ts

        ts = asyncio.run(asyncio.wait_for(read_frames(), 180))
        rc, _, err = up.wait(120)
        stuck.close()
    assert rc == 0, err
    assert up.summary["outcome"] == "landed"
    assert len(ts) > 20 and ts == sorted(ts) and ts[-1] > 50.0
