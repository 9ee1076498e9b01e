"""`roost plot` on bad run directories: one line naming what is wrong, exit status 2."""

import pytest

from harness import cli


@pytest.mark.parametrize("setup, message", [
    (lambda d: None, "no such directory"),
    (lambda d: d.mkdir(), "no scenario.yaml"),
    (lambda d: (d.mkdir(), (d / "scenario.yaml").write_text("name: x\n")), "no telemetry.mcap nor telemetry.jsonl"),
])
def test_bad_run_dir_is_one_line_and_exit_2(tmp_path, capsys, setup, message):
    run = tmp_path / "run"
    setup(run)
    assert cli.main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and err[0].startswith("roost plot: error:")


def test_scenario_errors_and_empty_telemetry_are_named(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.yaml").write_text("name: x\n")
    (run / "telemetry.jsonl").write_text('{"key": "roost/r/clock", "payload": {"t": 0}}\n')
    assert cli.main(["plot", str(run)]) == 2
    assert "scenario.yaml" in capsys.readouterr().err
    (run / "scenario.yaml").write_text(_scenario1().read_text())
    assert cli.main(["plot", str(run)]) == 2
    assert "no truth/drone samples" in capsys.readouterr().err


def test_a_damaged_mcap_alone_is_one_line_naming_it(tmp_path, capsys):
    """A run killed before its recorder closed the MCAP, with no JSONL beside it to fall back on."""
    run = tmp_path / "run"
    run.mkdir()
    (run / "scenario.yaml").write_text(_scenario1().read_text())
    (run / "telemetry.mcap").write_bytes(b"\x89MCAP0\r\n" + bytes(100))   # the magic, then nothing whole
    assert cli.main(["plot", str(run)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("roost plot: error:")
    assert "telemetry.mcap: not a complete MCAP file" in err[0]


def _scenario1():
    from tests.support import SCENARIOS
    return SCENARIOS / "scenario1.yaml"


def test_band_ellipses_are_the_k_sigma_contours_of_the_prediction_covariance():
    import math

    import numpy as np

    from gcs.plots import band
    from guidance_service.error_analysis import prediction_covariance

    q = np.array([500.0, 0.0, 100.0, math.pi / 2, 24.0, 500.0])
    A = np.random.default_rng(5).standard_normal((6, 6)) * [1.0, 1.0, 0.3, 0.002, 0.02, 0.5]
    P = A @ A.T
    t = np.array([130.0, 150.0, 170.0])
    covs = prediction_covariance(q, P, t)
    for (c, w, h, ang), C in zip(band(q, P, t, k=3.0), covs):
        H = C[np.ix_([1, 0], [1, 0])]                 # (east, north), the plot's axes
        a = math.radians(ang)
        major = c + 0.5 * w * np.array([math.cos(a), math.sin(a)])
        minor = c + 0.5 * h * np.array([-math.sin(a), math.cos(a)])
        for p in (major, minor):
            d = p - c
            assert math.sqrt(d @ np.linalg.solve(H, d)) == pytest.approx(3.0, rel=1e-9)
        assert w >= h > 0
