"""Campaigns: the engine locally and on a real Dask cluster (worker killed mid-campaign), the campaign
directory killed with SIGKILL and resumed, sweeps validated like the scenario file, statistics and
progress."""

from __future__ import annotations

import io
import json
import math
import operator
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest

from harness import campaign, montecarlo
from roost import jsonlog, scenario, udp
from harness import engine, proportion, sweep
from roost.errors import InputError
from harness.progress import Progress
from tests.support import roost_cmd
from tests.dask_support import LoopbackCluster
from tests.sitl_support import SITL_SCENARIOS

SHORT = SITL_SCENARIOS / "sitl_short.yaml"     # about 55 s of sim per run
RUNS = 4


def _plan(runs=RUNS, sets=()):
    return campaign.Plan.build(str(SHORT), scenario.read_raw(SHORT), runs, list(sets))


def _strip(rec: dict) -> dict:
    return {k: v for k, v in rec.items() if k not in campaign.TIMING_FIELDS}


def _by_key(records) -> dict:
    return {(r["point"], r["seed"]): _strip(r) for r in records}


def _summary(directory: Path) -> dict:
    s = json.loads((directory / campaign.SUMMARY).read_text())
    s.pop("timing")
    return s


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted local campaign of RUNS seeds: its directory."""
    d = tmp_path_factory.mktemp("reference")
    plan = _plan()
    campaign.create(plan, d)
    campaign.execute(plan, d, workers=2, show_progress=False)
    return d


def _run_cli(*args, timeout=120):
    return subprocess.run(roost_cmd() + list(args), capture_output=True, text=True, timeout=timeout)


# --- engine ----------------------------------------------------------------------------------------


def _square(x):
    return x * x


def test_engine_local_pool_gives_every_item_once():
    items = list(range(23))
    for workers, batch in [(1, 1), (2, 1), (2, 4)]:
        got = list(engine.imap_unordered(_square, items, workers=workers, batch=batch))
        assert sorted(got) == [(x, x * x) for x in items]


def _blas_threads(_):
    import threadpoolctl
    return max(lib["num_threads"] for lib in threadpoolctl.threadpool_info())


def test_engine_runs_its_items_on_one_blas_thread():
    """A campaign's parallelism is its workers': a BLAS spinning on every core would halve a pool's."""
    for workers in (2, 1):
        assert {n for _, n in engine.imap_unordered(_blas_threads, range(4), workers=workers)} == {1}


def test_local_records_do_not_depend_on_worker_count(reference):
    """The per-seed record is a function of (scenario, seed): inline equals the 2-process pool."""
    plan = _plan()
    records, _ = jsonlog.read(reference / campaign.RESULTS)
    for point, seed in [(0, plan.points[0].scenario.seed + 1)]:
        inline = {"point": point, **campaign.run_seed(plan.points[point].scenario, seed)}
        assert _strip(inline) == _by_key(records)[(point, seed)]


def test_dask_cluster_same_records_and_a_killed_worker_loses_nothing(reference, tmp_path):
    want = _by_key(jsonlog.read(reference / campaign.RESULTS)[0])
    out = tmp_path / "dask"
    with LoopbackCluster(2, tmp_path / "cluster") as cluster:
        # The estimator's Monte Carlo too: the same summary on the cluster as in this process.
        mc = SITL_SCENARIOS.parent.parent / "scenarios" / "short_arc.yaml"
        res = _run_cli("montecarlo", str(mc), "--runs", "60", "--json", "--scheduler", cluster.address)
        assert res.returncode == 0, res.stderr
        got = json.loads(res.stdout)
        got.pop("time_per_fit_ms")
        assert got == montecarlo.run(scenario.load(mc), 60)[0].as_dict()

        # A connected client may stand for the address: several maps share it, and it stays open.
        client = engine.connect(cluster.address)
        try:
            for _ in range(2):
                assert sorted(engine.imap_unordered(operator.neg, range(5), scheduler=client)) == \
                    [(x, -x) for x in range(5)]
            assert client.status == "running"
        finally:
            client.close()

        proc = subprocess.Popen(roost_cmd() + ["campaign", str(SHORT), "--runs", str(RUNS), "--out", str(out),
                                               "--scheduler", cluster.address, "--json"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
        try:
            # Kill one worker once the first result is in: it is then busy with its next seed.
            deadline = time.monotonic() + 120
            while not (out / campaign.RESULTS).exists() or not jsonlog.read(out / campaign.RESULTS)[0]:
                assert proc.poll() is None, proc.communicate()
                assert time.monotonic() < deadline, "no result from the cluster"
                time.sleep(0.05)
            assert cluster.kill_busy_worker(0) >= 1           # it dies holding a seed in flight
            stdout, stderr = proc.communicate(timeout=180)
        finally:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
        assert proc.returncode == 0, stderr
    records = jsonlog.read(out / campaign.RESULTS)[0]
    assert len(records) == RUNS                         # none lost, none twice
    assert _by_key(records) == want                     # bit for bit the local run's records
    assert json.loads(stdout)["points"] == _summary(reference)["points"]


def test_unreachable_scheduler_is_one_line_and_exit_2(tmp_path):
    port = udp.free_port(kind=1)            # nothing listens there
    start = time.monotonic()
    res = _run_cli("campaign", str(SHORT), "--runs", "2", "--out", str(tmp_path / "c"),
                   "--scheduler", f"tcp://127.0.0.1:{port}", timeout=60)
    elapsed = time.monotonic() - start
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot reach a Dask scheduler" in lines[0] and str(port) in lines[0], res.stderr
    assert not (tmp_path / "c").exists()               # nothing started
    print(f"unreachable scheduler reported after {elapsed:.1f} s")


# --- results that survive --------------------------------------------------------------------------


def test_kill_9_at_a_random_point_then_resume_equals_the_uninterrupted_run(reference, tmp_path):
    out = tmp_path / "killed"
    rnd = random.Random()
    stop_after = rnd.randint(1, RUNS - 2)
    proc = subprocess.Popen(roost_cmd() + ["campaign", str(SHORT), "--runs", str(RUNS), "--out", str(out),
                                           "--jobs", "2", "--quiet"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(jsonlog.read(out / campaign.RESULTS)[0]) < stop_after:
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline
            time.sleep(rnd.uniform(0.0, 0.02))
        # no extra wait: on an idle machine the last seeds finish within a second, and the kill must
        # land before the campaign completes
    finally:
        os.killpg(proc.pid, signal.SIGKILL)     # the campaign and its pool, mid-flight
        proc.wait()
    assert not (out / campaign.SUMMARY).exists()
    before = (out / campaign.RESULTS).read_bytes()
    kept = len(jsonlog.read(out / campaign.RESULTS)[0])
    assert stop_after <= kept < RUNS
    with open(out / campaign.RESULTS, "ab") as f:
        f.write(b'{"point":0,"seed":4,"outcome":"lan')   # a record torn by the kill

    res = _run_cli("campaign", "--resume", str(out), "--json", "--jobs", "2", "--quiet")
    assert res.returncode == 0, res.stderr
    text = (out / campaign.RESULTS).read_bytes()
    assert text.startswith(before)                     # finished seeds kept as they were...
    records = jsonlog.read(out / campaign.RESULTS)[0]
    assert len(records) == RUNS == len(_by_key(records))    # ...none counted twice, none missing
    assert json.loads(res.stdout)["timing"]["runs_this_session"] == RUNS - kept   # ...none recomputed
    assert _summary(out) == _summary(reference)


def test_resume_refuses_new_options_and_a_missing_directory(tmp_path):
    res = _run_cli("campaign", str(SHORT), "--resume", str(tmp_path))
    assert res.returncode == 2 and "--resume" in res.stderr
    res = _run_cli("campaign", "--resume", str(tmp_path / "nothing"))
    assert res.returncode == 2 and "not a campaign directory" in res.stderr


def test_torn_tail_is_dropped_damage_elsewhere_is_reported(tmp_path):
    p = tmp_path / "r.jsonl"
    p.write_bytes(b'{"a": 1}\n{"a": 2}\n{"a"')
    assert jsonlog.read(p) == ([{"a": 1}, {"a": 2}], 18)
    with jsonlog.Writer(p) as w:
        w.append({"a": 3})
    assert [r["a"] for r in jsonlog.read(p)[0]] == [1, 2, 3]
    p.write_bytes(b'{"a": 1}\nnot json\n{"a": 2}\n')
    with pytest.raises(jsonlog.LogError, match="line 2"):
        jsonlog.read(p)


# --- sweeps ----------------------------------------------------------------------------------------


def test_set_builds_the_grid_through_the_scenario_parser():
    plan = _plan(runs=2, sets=["history.samples=25,50,150", "drone.gps.rate_hz=5,10"])
    assert [p.values for p in plan.points][:3] == [{"history.samples": 25, "drone.gps.rate_hz": 5},
                                                   {"history.samples": 25, "drone.gps.rate_hz": 10},
                                                   {"history.samples": 50, "drone.gps.rate_hz": 5}]
    assert [p.scenario.history.samples for p in plan.points] == [25, 25, 50, 50, 150, 150]
    assert [p.scenario.drone.gps.rate_hz for p in plan.points] == [5, 10] * 3
    assert len(plan.items()) == 12 and len(set(plan.items())) == 12
    ax = sweep.parse_set("wind.mean=[1, 0, 0],[0,2,0]")
    assert ax.values == ([1, 0, 0], [0, 2, 0])


@pytest.mark.parametrize("text, message", [
    ("history.samples=3", "with --set history.samples=3: history.samples: must be in [4, 100000], got 3"),
    ("history.sampels=30", "history.sampels: unknown key"),
    ("history.samples=many", "history.samples: must be an integer, got 'many'"),
    ("seed.x=1", "seed: not a mapping"),
    ("history.samples", "expected KEY=V1,V2"),
])
def test_bad_set_names_key_and_value(text, message):
    with pytest.raises(InputError) as exc:
        _plan(sets=[text])
    assert message in str(exc.value)


def test_bad_set_on_the_command_line_is_exit_2(tmp_path):
    res = _run_cli("campaign", str(SHORT), "--runs", "1", "--out", str(tmp_path / "c"),
                   "--set", "mission.max_touchdown_speed=1,-1")
    assert res.returncode == 2
    assert "mission.max_touchdown_speed=-1: mission.max_touchdown_speed: must be > 0, got -1" in res.stderr


# --- statistics and progress -----------------------------------------------------------------------


def test_wilson_interval_is_the_closed_form():
    """scipy's Wilson interval (harness.proportion) is the score interval written out, for every k ≤ n ≤ 60."""
    z = proportion.Z95
    assert z == pytest.approx(1.959963984540054, rel=1e-15)
    for n in range(1, 61):
        for k in range(n + 1):
            p, denom = k / n, 1.0 + z * z / n
            centre = (p + z * z / (2 * n)) / denom
            half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
            assert proportion.wilson(k, n) == pytest.approx((max(0.0, centre - half), min(1.0, centre + half)),
                                                            abs=1e-12)
    assert proportion.wilson(0, 0) == (0.0, 1.0)
    with pytest.raises(ValueError, match="k <= n"):
        proportion.wilson(3, 2)


def test_wilson_interval_values_and_coverage():
    # Reference values of the Wilson score interval (z = 1.96).
    assert proportion.wilson(0, 10) == pytest.approx((0.0, 0.27753), abs=1e-5)
    assert proportion.wilson(5, 10) == pytest.approx((0.23659, 0.76341), abs=1e-5)
    # The definition: the bounds are the p whose score |k/n − p| / √(p(1−p)/n) equals z.
    for k, n in [(98, 100), (3, 7), (150, 200)]:
        for b in proportion.wilson(k, n):
            assert abs(k / n - b) / math.sqrt(b * (1 - b) / n) == pytest.approx(proportion.Z95, rel=1e-9)
    # Coverage at n = 50, p = 0.9 by exact binomial enumeration: close to 95 %.
    n, p = 50, 0.9
    cover = sum(math.comb(n, k) * p ** k * (1 - p) ** (n - k)
                for k in range(n + 1) if proportion.wilson(k, n)[0] <= p <= proportion.wilson(k, n)[1])
    assert 0.93 < cover < 0.98


def test_statistics_of_records():
    recs = [{"seed": s, "outcome": o, "reason": r, "miss_distance": m, "predicted_miss_sigma": 1.0,
             "touchdown_time": 150.0 + s, "touchdown_relative_speed": 0.5}
            for s, o, r, m in [(1, "landed", "", 1.0), (2, "missed", "off the pad", 3.0),
                               (3, "landed", "", 1.0), (4, "landed", "", 1.0)]]
    recs.append({"seed": 5, "outcome": "timeout", "reason": "no verdict by sim.duration", "miss_distance": None,
                 "predicted_miss_sigma": None, "touchdown_time": None, "touchdown_relative_speed": None})
    st = campaign.statistics(list(reversed(recs)), 140.0)
    assert st["outcomes"] == {"landed": 3, "missed": 1, "timeout": 1}
    assert st["landed_interval"] == list(proportion.wilson(3, 5))
    assert st["miss_rms"] == pytest.approx(math.sqrt(12 / 4)) and st["miss_ratio"] == pytest.approx(math.sqrt(3))
    assert st["touchdown_after_tw"]["median"] == pytest.approx(12.5) and st["touchdown_after_tw"]["max"] == 14
    assert st["miss_reasons"] == {"no verdict by sim.duration": 1, "off the pad": 1}


def test_progress_plain_lines_and_live_bar():
    now = [0.0]
    out = io.StringIO()
    bar = Progress(10, stream=out, live=False, clock=lambda: now[0], every=5.0, label="s")
    for i in range(10):
        now[0] += 1.0
        bar.update(landed=i % 2 == 0)
    bar.close()
    lines = out.getvalue().splitlines()
    assert lines[0] == "s: 1/10 runs (10 %), 1.00 runs/s, ETA 0m09s, landed 1/1"
    assert lines[-1] == "s: 10/10 runs (100 %), 1.00 runs/s, ETA 0m00s, landed 5/10"
    assert len(lines) == 3                                     # at 1, 6 and 10 runs: not every run
    live = io.StringIO()
    bar = Progress(4, done=2, landed=2, stream=live, live=True, clock=lambda: now[0], every=0.0)
    now[0] += 2.0
    bar.update(landed=True)
    assert live.getvalue().startswith("\r[##################......] 3/4 runs (75 %), 0.50 runs/s, ETA 0m02s")


# --- pictures --------------------------------------------------------------------------------------


def _synthetic_campaign(directory: Path) -> dict:
    """A finished 2×2 sweep with made-up records (no flights): point i lands i+1 of 4 seeds."""
    plan = _plan(runs=4, sets=["history.samples=20,150", "drone.gps.rate_hz=5,10"])
    campaign.create(plan, directory)
    with jsonlog.Writer(directory / campaign.RESULTS) as log:
        for point, seed in plan.items():
            k = seed - plan.points[point].scenario.seed
            landed = k <= point
            log.append({"point": point, "seed": seed, "outcome": "landed" if landed else "missed",
                        "reason": "" if landed else "off the pad", "t_battery_low": 35.0,
                        "touchdown_time": 55.0 + k, "miss_distance": 1.0 + k, "predicted_miss_sigma": 2.0,
                        "touchdown_relative_speed": 0.4, "sim_time": 55.0 + k})
    summary = campaign.summarize(plan, jsonlog.read(directory / campaign.RESULTS)[0])
    (directory / campaign.SUMMARY).write_text(json.dumps(summary))
    return summary


def test_roost_plot_of_a_campaign_directory(tmp_path):
    import matplotlib.image

    from gcs import campaign_plots

    summary = _synthetic_campaign(tmp_path / "c")
    series = campaign_plots.sweep_series(summary)
    assert [s["label"] for s in series] == ["drone.gps.rate_hz=5", "drone.gps.rate_hz=10"]
    assert series[0]["x"].tolist() == [20, 150]
    assert series[0]["y"].tolist() == [0.25, 0.75] and series[1]["y"].tolist() == [0.5, 1.0]
    assert series[1]["hi"][1] == 1.0 and series[1]["lo"][1] == pytest.approx(proportion.wilson(4, 4)[0])
    res = _run_cli("plot", str(tmp_path / "c"))
    assert res.returncode == 0, res.stderr
    names = [Path(line).name for line in res.stdout.split()]
    assert names == ["miss.png", "miss_vs_sigma.png", "touchdown.png", "sweep.png"]
    for line in res.stdout.split():
        img = matplotlib.image.imread(line)
        assert img.shape[0] > 300 and img.shape[1] > 500 and img[..., :3].std() > 0.05   # drawn, not blank


def test_roost_plot_of_an_unfinished_campaign_says_so(tmp_path):
    _synthetic_campaign(tmp_path / "c")
    (tmp_path / "c" / campaign.SUMMARY).unlink()
    res = _run_cli("plot", str(tmp_path / "c"))
    assert res.returncode == 2 and "--resume" in res.stderr and len(res.stderr.strip().splitlines()) == 1
