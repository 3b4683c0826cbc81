"""Command line: bad values exit 2 with a message naming the problem, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from hrp2_suspension.cli import main

VENV_BIN = Path(sys.executable).parent


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "moonwalk"], "moonwalk"),
        (["run", "walk", "--speed-kmh", "-1"], "--speed-kmh"),
        (["run", "walk", "--speed-kmh", "0"], "--speed-kmh"),
        (["run", "walk", "--speed-kmh", "6"], "--speed-kmh"),
        (["run", "walk", "--speed-kmh", "nan"], "--speed-kmh"),
        (["run", "walk", "--speed-kmh", "inf"], "--speed-kmh"),
        (["run", "walk", "--duration", "0"], "--duration"),
        (["run", "walk", "--duration", "-1"], "--duration"),
        (["run", "walk", "--duration", "nan"], "--duration"),
        (["run", "walk", "--duration", "4000"], "--duration"),
        (["run", "walk", "--step-period", "-1"], "--step-period"),
        (["run", "walk", "--ds-ratio", "0.9"], "--ds-ratio"),
        (["run", "walk", "--duration", "7", "--fault", "kill_stabilizer"], "--graph"),
        (["run", "walk", "--duration", "5", "--fault", "imu_nan"], "--fault-at"),
        (["run", "walk", "--duration", "7", "--fault", "imu_nan", "--fault-duration", "-1"],
         "--fault-duration"),
        (["run", "walk", "--duration", "7", "--fault", "ref_delay", "--fault-delay", "60"],
         "--fault-delay"),
        (["faults", "--duration", "3"], "--duration"),
        (["faults", "--speeds", "9"], "--speeds"),
        (["faults", "--realtime-priority", "120"], "--realtime-priority must be 0-98"),
        (["faults", "--processes", "separate", "--wiring", "in-process"],
         "--processes separate runs on the graph"),
    ],
)
def test_bad_run_values_exit_2(argv, needle, capsys) -> None:
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert needle in captured.err
    assert "error" in captured.err
    assert "Traceback" not in captured.err
    assert captured.out == ""


def test_unknown_scenario_lists_the_known_ones(capsys) -> None:
    assert main(["run", "moonwalk"]) == 2
    assert "walk" in capsys.readouterr().err.replace("moonwalk", "")


def test_argparse_errors_exit_2(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "walk", "--speed-kmh", "fast"])
    assert exc.value.code == 2
    assert "--speed-kmh" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main([])
    assert exc.value.code == 2


@pytest.mark.parametrize("period", ["0.1", "5"])
def test_step_period_out_of_gait_range_exit_2(period, capsys) -> None:
    assert main(["run", "walk", "--step-period", period, "--duration", "0.1"]) == 2
    assert "--step-period" in capsys.readouterr().err


def test_negative_seed_exit_2(capsys) -> None:
    assert main(["run", "walk", "--seed", "-1", "--duration", "0.1"]) == 2
    assert "--seed" in capsys.readouterr().err


def test_console_script_reports_without_traceback() -> None:
    script = VENV_BIN / "hrp2-suspension"
    assert script.exists(), script
    proc = subprocess.run(
        [str(script), "run", "walk", "--speed-kmh", "9"],
        capture_output=True, text=True, timeout=60,
    )
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "--speed-kmh" in proc.stderr
    assert "9" in proc.stderr


def test_every_scenario_knob_is_a_run_option() -> None:
    # cmd_run builds ScenarioOptions from the options of the same names
    from dataclasses import fields

    from hrp2_suspension.cli import build_parser
    from hrp2_suspension.sim.scenarios import ScenarioOptions

    args = vars(build_parser().parse_args(["run", "walk"]))
    assert {f.name for f in fields(ScenarioOptions)} <= set(args)
