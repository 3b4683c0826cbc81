"""Issue 13: ``hrp2-suspension envelope`` -- the grid, a cell's row, failures kept with their
reason, resuming an interrupted sweep, worker processes and a local Dask cluster."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hrp2_suspension import envelope
from hrp2_suspension.cli import main


def test_the_grid_is_every_combination_once() -> None:
    cells = envelope.grid([1.0, 2.0], [("operator", 0.0, 0.0), ("push", 20.0, 90.0)], 8,
                          envelope.STRATEGIES)
    assert len(cells) == 2 * 2 * 8 * 2
    assert len({c.key for c in cells}) == len(cells)
    with pytest.raises(ValueError, match="disturbance"):
        envelope.grid([1.0], [("earthquake", 1.0, 0.0)], 8, envelope.STRATEGIES)
    assert envelope.parse_range("1.0:3.6:0.2")[-1] == 3.6
    assert len(envelope.parse_range("1.0:3.6:0.2")) == 14
    with pytest.raises(ValueError, match="LO:HI:STEP"):
        envelope.parse_range("3:1:0.2")


# a simulated cell (9.9 s of sim), run in a worker process once for the module
HELD = envelope.Cell(1.35, "operator", 0.0, 3, 8, "capture_point", "immediate")


@pytest.fixture(scope="module")
def held_in_a_worker(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """HELD's row from a spawned worker process (``sweep`` with two workers)."""
    jsonl = tmp_path_factory.mktemp("worker") / "w.cells.jsonl"
    (row,) = envelope.sweep([HELD], jsonl, workers=2, progress=False)
    return row


def test_a_cell_holds_or_keeps_why_not(held_in_a_worker: dict) -> None:
    held = held_in_a_worker
    assert held["holds"] and held["outcome"] == "held"
    assert held["trigger"] == "operator" and held["t_judge"] == pytest.approx(5.9)
    assert held["t_s_minus_t_judge_s"] <= 0.1 and held["steps_after_judge"] <= 1
    refused = envelope.run_cell(envelope.Cell(4.5, "operator", 0.0, 0, 8, "capture_point",
                                              "immediate"))
    assert not refused["holds"] and refused["outcome"] == "refused"
    assert "4.5 km/h is above the maximum 4 km/h" in refused["error"]  # no gait that fast


def test_the_outcome_of_a_run() -> None:
    base = {"suspended": True, "fell": False, "t_judge": 5.3, "t_disturbance": 5.3,
            "steps_after_judge": 1}
    assert envelope.classify(base) == (True, "held")
    assert envelope.classify({**base, "steps_after_judge": 2}) == (False, "steps")
    assert envelope.classify({**base, "fell": True}) == (False, "fell")
    # judged by the walk itself before the disturbance came: no stop of it was tested
    assert envelope.classify({**base, "t_judge": 3.7}) == (False, "judged first")
    assert envelope.classify({**base, "t_disturbance": None}) == (False, "judged first")
    assert envelope.classify({**base, "suspended": False, "t_judge": None}) == (
        False, "not judged")


def _fake(cell: envelope.Cell) -> dict:
    return {"key": cell.key, "speed_kmh": cell.speed_kmh, "strategy": cell.strategy,
            "gate": cell.gate, "holds": cell.speed_kmh < 2.0, "stop_distance_m": 0.1,
            "t_s_minus_t_judge_s": 0.01}


def test_an_interrupted_sweep_resumes_from_what_it_wrote(tmp_path: Path) -> None:
    cells = envelope.grid([1.0, 2.0, 3.0], [("operator", 0.0, 0.0)], 2, envelope.STRATEGIES)
    jsonl = tmp_path / "e.cells.jsonl"
    # an earlier sweep wrote three cells and was cut in the middle of the fourth line
    jsonl.write_text("".join(json.dumps(_fake(c)) + "\n" for c in cells[:3]) + '{"key": "1|')
    ran: list[str] = []

    def counting(cell: envelope.Cell) -> dict:
        ran.append(cell.key)
        return _fake(cell)

    rows = envelope.sweep(cells, jsonl, workers=1, progress=False, fn=counting)
    assert [r["key"] for r in rows] == [c.key for c in cells]
    assert ran == [c.key for c in cells[3:]]  # the three written ones were not run again
    again = envelope.sweep(cells, jsonl, workers=1, progress=False, fn=counting)
    assert again == rows and len(ran) == len(cells) - 3
    summary = envelope.summary(rows)
    assert summary["capture_point/immediate"]["every_cell_held_up_to_kmh"] == 1.0


def test_worker_processes_and_the_command(tmp_path: Path, capsys) -> None:
    out = tmp_path / "env.json"
    png = tmp_path / "env.png"
    # 4.5 km/h is refused at once: the pool and the bookkeeping, not the physics, are tested
    assert main(["envelope", "--speeds", "4.5", "--instants", "2", "--workers", "2",
                 "--json", str(out), "--plot", str(png)]) == 0
    data = json.loads(out.read_text())
    assert len(data["cells"]) == 2 * 2 * 2
    assert {c["outcome"] for c in data["cells"]} == {"refused"}
    assert png.stat().st_size > 5_000
    assert "0/4 cells held" in capsys.readouterr().out
    assert main(["envelope", "--modes", "capture_point/now", "--json", str(out)]) == 2


def test_a_local_dask_cluster_on_loopback_runs_the_cells(tmp_path: Path,
                                                         held_in_a_worker: dict) -> None:
    """A simulated cell and refused ones through a Dask cluster on 127.0.0.1: the simulated
    cell's row is the worker process's (all but the wall time)."""
    import dask
    from distributed import LocalCluster

    cells = [HELD, *envelope.grid([4.5], [("operator", 0.0, 0.0)], 2, envelope.STRATEGIES)]
    # its scratch space (lock files) in the test's own folder, not left in the temp directory
    with dask.config.set({"temporary-directory": str(tmp_path)}), LocalCluster(
            n_workers=1, processes=False, protocol="tcp://", host="127.0.0.1",
            dashboard_address=None) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        rows = envelope.sweep(cells, tmp_path / "d.cells.jsonl",
                              cluster=cluster.scheduler_address, progress=False)
    assert [r["key"] for r in rows] == [c.key for c in cells]
    assert all(r["outcome"] == "refused" for r in rows[1:])
    through_dask, in_a_worker = ({k: v for k, v in r.items() if k != "wall_s"}
                                 for r in (rows[0], held_in_a_worker))
    assert through_dask["outcome"] == "held"
    assert through_dask == in_a_worker


def test_no_scheduler_at_the_cluster_address_is_a_clear_error(tmp_path: Path) -> None:
    from hrp2_suspension.core.errors import Hrp2Error

    cells = envelope.grid([4.5], [("operator", 0.0, 0.0)], 1, envelope.STRATEGIES[:1])
    with pytest.raises(Hrp2Error, match="no Dask scheduler"):
        envelope.sweep(cells, tmp_path / "x.cells.jsonl", cluster="tcp://127.0.0.1:9",
                       progress=False, cluster_timeout_s=1.0)
