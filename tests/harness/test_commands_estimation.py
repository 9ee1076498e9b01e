"""`roost history`, `roost estimate`, `roost montecarlo` (README): the history → CSV → estimate round
trip, the JSON shapes, and one-line errors with exit status 2 for bad files and bad options."""

import json
import subprocess

import numpy as np
import pytest

from guidance_service import estimation
from harness import cli, montecarlo
from roost import circle, scenario
from harness import historyio
from sitl import history
from tests.support import SCENARIOS, roost_cmd

SIGMA = "2.7,2.7,1.2,0.02"


def _run(argv, capsys):
    code = cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


def test_history_csv_estimate_json_round_trip(tmp_path, capsys):
    scn = scenario.load(SCENARIOS / "left_late_uneven.yaml")
    paths = [tmp_path / "a.csv", tmp_path / "b.csv"]
    for seed, p in zip((11, 12), paths):
        code, _, err = _run(["history", str(SCENARIOS / "left_late_uneven.yaml"), "-o", str(p), "--seed", str(seed)],
                            capsys)
        assert code == 0 and err == ""
    code, out, err = _run(["estimate", *map(str, paths), "--noise-std", SIGMA, "--json"], capsys)
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert len(lines) == 2
    for seed, line in zip((11, 12), lines):
        d = json.loads(line)
        assert list(d["q"]) == list(circle.PARAMS)
        assert d["converged"] is True and isinstance(d["iterations"], int)
        cov = np.array(d["cov"])
        assert cov.shape == (6, 6) and np.allclose(cov, cov.T)
        # The same as fitting the in-memory history (the file keeps 12 significant digits).
        t, Y = history.measurements(scn, seed=seed)
        f = estimation.fit(t, Y, scn.history.noise_std.vector)
        q = np.array(list(d["q"].values()))
        assert np.all(np.abs(montecarlo.error(q, f.q)) <= 1e-6 * f.std)
        assert np.allclose(cov, f.cov, rtol=1e-5, atol=1e-12)
        # ...and within a few σ of the truth.
        assert np.all(np.abs(montecarlo.error(q, scn.aircraft.q)) < 5 * f.std)


def test_plain_estimate_is_a_table_with_sigmas(tmp_path, capsys):
    p = tmp_path / "h.csv"
    t, Y = history.measurements(scenario.load(SCENARIOS / "scenario1.yaml"))
    historyio.write(p, t, Y)
    code, out, _ = _run(["estimate", str(p), "--noise-std", SIGMA], capsys)
    assert code == 0
    assert "converged" in out and out.count("±") == 6 and "rho" in out


def test_history_file_is_exact_to_12_digits_and_columns_may_be_reordered(tmp_path):
    t, Y = history.measurements(scenario.load(SCENARIOS / "scenario2.yaml"))
    p = tmp_path / "h.csv"
    historyio.write(p, t, Y)
    t2, Y2 = historyio.read(p)
    assert np.allclose(t2, t, rtol=1e-11, atol=1e-13) and np.allclose(Y2, Y, rtol=1e-11, atol=1e-13)
    lines = p.read_text().splitlines()
    assert lines[0] == "t,x,y,z,psi"
    swapped = ["psi,z,y,x,t"] + [",".join(reversed(ln.split(","))) for ln in lines[1:]]
    q = tmp_path / "swapped.csv"
    q.write_text("\n".join(swapped) + "\n\n")
    t3, Y3 = historyio.read(q)
    assert np.array_equal(t3, t2) and np.array_equal(Y3, Y2)


def test_fast_history_parser_agrees_with_the_line_by_line_one():
    t, Y = history.measurements(scenario.load(SCENARIOS / "scenario2.yaml"))
    text = "t,x,y,z,psi\n" + "".join(f"{a:.12g},{b:.17g},{c:.5g},{d:.12e},{e:.12g}\n" for a, (b, c, d, e) in zip(t, Y))
    lines = text.splitlines()
    rows = historyio._parse_rows(lines, lines[0].split(","), "x")
    fast = historyio._parse_fast(text)
    assert fast is not None
    assert np.array_equal(fast[0], rows[:, 0]) and np.array_equal(fast[1], rows[:, 1:])
    # What the fast path does not take, the line-by-line one reads the same way float() does.
    for odd in (text.replace("\n", "\r\n"), text.replace("\n", "\n\n"), text.replace(",1", ",1_0", 3)):
        a = historyio.parse(odd)
        lines = odd.splitlines()
        rows = historyio._parse_rows(lines, lines[0].split(","), "x")
        assert np.array_equal(a[0], rows[:, 0]) and np.array_equal(a[1], rows[:, 1:])


BAD_FILES = [
    ("", "line 1: missing header"),
    ("t,x,y,z\n1,2,3,4\n", "line 1: header must name the columns t,x,y,z,psi"),
    ("t,x,y,z,psi\n", "no samples after the header"),
    ("t,x,y,z,psi\n0,1,2,3,0.1\n1,1,2,3\n", "line 3: expected 5 columns, got 4"),
    ("t,x,y,z,psi\n0,1,2,3,0.1\n1,1,2,3,0.1\n2,1,abc,3,0.1\n", "line 4: y: not a number: 'abc'"),
    ("t,x,y,z,psi\n0,1,2,3,nan\n", "line 2: psi: must be finite, got nan"),
    ("t,x,y,z,psi\n0,1,2,3\n1,1,2,3,0.1,7\n", "line 2: expected 5 columns, got 4"),   # 10 cells in all
    ("t,x,y,z,psi\n0,1,2,3,0.1\n \n1,1,2,3,0.1,7\n", "line 4: expected 5 columns, got 6"),
]


@pytest.mark.parametrize("text,message", BAD_FILES, ids=[m for _, m in BAD_FILES])
def test_bad_history_files_name_file_and_line(tmp_path, capsys, text, message):
    p = tmp_path / "bad.csv"
    p.write_text(text)
    code, out, err = _run(["estimate", str(p), "--noise-std", SIGMA], capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and f"{p}: {message}" in err


def test_degenerate_history_is_exit_2_naming_the_file(tmp_path, capsys):
    p = tmp_path / "line.csv"
    t = np.linspace(0, 100, 20)
    historyio.write(p, t, np.column_stack([20 * t, 0 * t, 100 + 0 * t, 0 * t]))
    code, _, err = _run(["estimate", str(p), "--noise-std", SIGMA], capsys)
    assert code == 2 and err.count("\n") == 1 and f"{p}: straight-line history" in err


@pytest.mark.parametrize("bad", ["1,2,3", "1,2,3,x", "1,2,3,-0.1", "1,2,3,inf", ""])
def test_bad_noise_std_is_exit_2(tmp_path, capsys, bad):
    p = tmp_path / "h.csv"
    historyio.write(p, *history.measurements(scenario.load(SCENARIOS / "scenario1.yaml")))
    code, _, err = _run(["estimate", str(p), "--noise-std", bad], capsys)
    assert code == 2 and err.count("\n") == 1 and "--noise-std: expected 4 comma-separated numbers" in err


def test_missing_file_is_exit_2_from_the_console_script(tmp_path):
    res = subprocess.run(roost_cmd() + ["estimate", str(tmp_path / "absent.csv"), "--noise-std", SIGMA],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and res.stdout == ""
    assert res.stderr.count("\n") == 1 and "absent.csv: cannot read" in res.stderr


def test_montecarlo_json_is_the_module_summary(capsys):
    code, out, _ = _run(["montecarlo", str(SCENARIOS / "short_arc.yaml"), "--runs", "40", "--json"], capsys)
    assert code == 0
    d = json.loads(out)
    assert d["runs"] == 40 and d["failures"] == 0 and d["time_per_fit_ms"] > 0
    assert list(d["params"]) == list(circle.PARAMS)
    want, _ = montecarlo.run(scenario.load(SCENARIOS / "short_arc.yaml"), 40)
    for name, p in want.params.items():
        assert set(d["params"][name]) == {"bias", "std", "crlb_std", "var_ratio", "bias_sigma"}
        assert d["params"][name]["var_ratio"] == pytest.approx(p.var_ratio, rel=1e-12)
        got = d["params"][name]
        assert got["bias_sigma"] == pytest.approx(got["bias"] / got["crlb_std"], rel=1e-12)
        assert got["var_ratio"] == pytest.approx((got["std"] / got["crlb_std"]) ** 2, rel=1e-12)
    assert d["nees_mean"] == pytest.approx(want.nees_mean, rel=1e-12)
    lo, hi = d["nees_interval"]
    assert lo < 6 < hi


def test_montecarlo_plain_prints_a_table(capsys):
    code, out, _ = _run(["montecarlo", str(SCENARIOS / "scenario1.yaml"), "--runs", "5"], capsys)
    assert code == 0 and "var_ratio" in out and "NEES mean" in out and out.count("\n") == 9
