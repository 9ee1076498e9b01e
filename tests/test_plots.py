"""`roost plot` on bad run directories: one line naming what is wrong, exit status 2."""

import pytest

from roost import cli


@pytest.mark.parametrize("setup, message", [
    (lambda d: None, "no such directory"),
    (lambda d: d.mkdir(), "no scenario.yaml"),
    (lambda d: (d.mkdir(), (d / "scenario.yaml").write_text("name: x\n")), "no telemetry.jsonl"),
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


def _scenario1():
    from tests.conftest import SCENARIOS
    return SCENARIOS / "scenario1.yaml"
