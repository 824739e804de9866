"""Sweeps: the runs a [sweep] table expands to, and the same table on any number of Dask workers."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import dask
import numpy as np
import pyarrow.parquet
import pytest

from smartbrake.cli import main as smartbrake
from smartbrake.errors import InputError
from smartbrake.scenarios.load import validate_text
from smartbrake.scenarios.plots import PLOTS, parameter_unit
from smartbrake.scenarios.sweep import run_chunk, run_sweep, sweep_runs
from smartbrake.scenarios.sweep_engine import local_engine, open_engine
from test_scenario_runner import scenario_text

GRID = scenario_text("grid") + """
[sweep]
method = "grid"

[sweep.plant]
k_dc = ["0.3 MPa/V", "0.35 MPa/V", "0.4 MPa/V"]
k_pc = ["30 1/s", "40 1/s"]
"""

MONTE_CARLO = scenario_text("mc") + """
[sweep]
method = "monte_carlo"
seed = 7
samples = 10

[sweep.plant.k_dc]
distribution = "uniform"
low = "0.245 MPa/V"
high = "0.455 MPa/V"

[sweep.plant.k_po]
distribution = "normal"
mean = "70 1/s"
std = "5 1/s"
"""


def load(text: str):
    scenario, problems = validate_text(text, "sweep.toml", Path("."))
    assert problems == [], problems
    return scenario


def test_a_grid_is_every_combination_first_axis_slowest() -> None:
    """Axes in the FMU's variable-table order (k_pc before k_dc), whatever the file's order."""
    runs = sweep_runs(load(GRID))
    assert [list(r.values) for r in runs] == [["plant.k_pc", "plant.k_dc"]] * 6
    assert [(r.values["plant.k_pc"], r.values["plant.k_dc"]) for r in runs] == [
        (30.0, 3e5), (30.0, 3.5e5), (30.0, 4e5), (40.0, 3e5), (40.0, 3.5e5), (40.0, 4e5)]
    assert [r.index for r in runs] == list(range(6))


def test_monte_carlo_draws_come_from_the_seed_in_axis_order() -> None:
    scenario = load(MONTE_CARLO)
    runs = sweep_runs(scenario)
    rng = np.random.default_rng(7)
    k_po, k_dc = rng.normal(70.0, 5.0, 10), rng.uniform(0.245e6, 0.455e6, 10)  # table order: k_po, then k_dc
    assert [r.values["plant.k_dc"] for r in runs] == pytest.approx(k_dc, rel=1e-12)
    assert [r.values["plant.k_po"] for r in runs] == pytest.approx(k_po, rel=1e-12)
    assert sweep_runs(scenario) == runs
    assert sweep_runs(load(MONTE_CARLO.replace("seed = 7", "seed = 8"))) != runs


@pytest.fixture(scope="module")
def fmus(fmu_build) -> dict[str, Path]:
    return {"HydraulicBrake": fmu_build("HydraulicBrake"), "BrakeController": fmu_build("BrakeController")}


@pytest.fixture(scope="module", autouse=True)
def dask_scratch(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """Dask's scratch space (the scheduler's and the workers') in the tests' folder, not in TMPDIR."""
    import dask

    folder = tmp_path_factory.mktemp("dask")
    with dask.config.set({"temporary-directory": str(folder)}):
        yield folder


@pytest.fixture(scope="module")
def engine():
    """The default local pool, two worker processes, for the module."""
    with local_engine(2) as e:
        yield e


@pytest.fixture()
def in_process_client():
    """A Dask cluster in this process (one worker thread): the path of ``--scheduler ADDRESS``."""
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=None) as cluster, \
            Client(cluster) as c:
        yield c


def test_the_table_is_the_same_on_two_workers_one_worker_and_in_process(engine, in_process_client, fmus,
                                                                          tmp_path: Path) -> None:
    scenario = load(MONTE_CARLO)
    two = run_sweep(scenario, tmp_path / "two", engine=engine, fmus=fmus)
    assert two.workers == 2
    one = run_sweep(scenario, tmp_path / "one", client=in_process_client, fmus=fmus)
    assert one.workers == 1
    serial = run_chunk(scenario, sweep_runs(scenario), {k: p.read_bytes() for k, p in fmus.items()})
    assert two.rows == one.rows == serial
    # the physics: the final pressure of the open-loop step is k_dc * 2 V in every run
    for row in two.rows:
        assert row["final pressure"] == pytest.approx(row["plant.k_dc"] * 2.0, rel=1e-3)
        assert row["final pressure passed"] == (0.69e6 <= row["final pressure"] <= 0.71e6)
        assert row["verdict"] == ("pass" if row["final pressure passed"] and row["stays below 0.8 MPa passed"] else "fail")
    table = pyarrow.parquet.read_table(tmp_path / "two" / "results.parquet").to_pylist()
    assert table == two.rows
    assert (tmp_path / "two" / "results.csv").read_text().splitlines()[0].startswith('"run","plant.k_po","plant.k_dc"')
    # one plot per check, named after it, and the worst case's report with its figures: drawn by the
    # workers, the same files from either engine
    names = ["final-pressure.png", "stays-below-0.8-mpa.png", "worst_case.png", "worst_case/report.html",
             "worst_case/summary.json", "worst_case/timeseries.csv", *(f"worst_case/{p}" for p in PLOTS)]
    for name in names:
        assert (tmp_path / "two" / name).is_file(), name
        assert (tmp_path / "two" / name).stat().st_size == (tmp_path / "one" / name).stat().st_size or \
            name.endswith((".html", ".json")), name  # the page and summary name the run's time
    assert [p.name for p in two.files[2:]] == ["final-pressure.png", "stays-below-0.8-mpa.png", "report.html",
                                               "worst_case.png"]
    assert not (tmp_path / "two" / "worst_case" / "timeseries.mf4").exists()  # MF4 on request only
    worst = two.worst()
    summary = json.loads((tmp_path / "two" / "worst_case" / "summary.json").read_text())
    assert summary["plant_parameters"]["k_dc"] == worst["plant.k_dc"]
    assert [c["value"] for c in summary["checks"]] == [worst["final pressure"], worst["stays below 0.8 MPa"]]
    page = (tmp_path / "two" / "worst_case" / "report.html").read_text()
    assert all(f'<img src="{p}"' in page for p in PLOTS)


def test_the_worst_case_is_the_run_furthest_outside_a_bound(engine, fmus) -> None:
    table = run_sweep(load(GRID), None, engine=engine, fmus=fmus)
    worst = table.worst()
    # final pressure 2 V * k_dc: furthest from [0.69, 0.71] MPa at k_dc = 0.3 MPa/V (0.6 MPa, 13 % below)
    # or 0.4 MPa/V (0.8 MPa, 12.7 % above the max; also at the 0.8 MPa limit): the low one
    assert worst["plant.k_dc"] == 3e5
    assert table.failed == 4
    assert math.isfinite(worst["final pressure"])


def test_the_local_cluster_listens_on_loopback_only(dask_scratch: Path) -> None:
    """``local_cluster`` (the emergency sweep's) is a Dask cluster on the loopback interface."""
    from distributed import Client

    from smartbrake.scenarios.sweep import local_cluster

    with local_cluster(2, dask_scratch) as cluster, Client(cluster) as client:
        info = client.scheduler_info()
        assert client.scheduler.address.startswith("tcp://127.0.0.1:")
    assert len(info["workers"]) == 2
    assert all(address.startswith("tcp://127.0.0.1:") for address in info["workers"])


def test_kept_instances_give_the_rows_of_fresh_ones_bit_for_bit(fmus: dict[str, Path]) -> None:
    """A worker keeps one instance per FMU, reset with fmi2Reset between runs."""
    from smartbrake.scenarios import sweep

    scenario = load(MONTE_CARLO)
    runs = sweep_runs(scenario)
    blobs = {k: p.read_bytes() for k, p in fmus.items()}
    fresh = run_chunk(scenario, runs, blobs, keep_loaded=False)
    kept = run_chunk(scenario, runs[:4], blobs) + run_chunk(scenario, runs[4:], blobs)
    assert kept == fresh
    runner = next(r for key, r in sweep._RUNNERS.items() if key[0] is True)
    slots = list(runner._kept.values())
    assert sorted(s.name for s in slots) == ["controller", "plant"]
    instances = [s._component.value for s in slots]
    assert all(instances)
    # the same instances again (not reloaded), in reverse order: the same rows
    again = [row for run in reversed(runs) for row in run_chunk(scenario, [run], blobs)]
    assert [s._component.value for s in slots] == instances
    assert again[::-1] == fresh


@pytest.mark.parametrize("where", ["local pool", "distributed"])
def test_ctrl_c_writes_the_finished_rows_marked_partial(where: str, fmus: dict[str, Path], tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch, request) -> None:
    import tqdm

    from smartbrake.scenarios.sweep import SweepInterrupted

    class Interrupting(tqdm.tqdm):  # type: ignore[misc]
        def update(self, n: float | None = 1) -> bool | None:  # Ctrl-C right after the first chunk came in
            super().update(n)
            raise KeyboardInterrupt

    monkeypatch.setattr(tqdm, "tqdm", Interrupting)
    scenario = load(MONTE_CARLO)
    given = {"workers": 1} if where == "local pool" else {"client": request.getfixturevalue("in_process_client")}
    with pytest.raises(SweepInterrupted) as info:
        run_sweep(scenario, tmp_path / "cut", fmus=fmus, **given)
    table = info.value.table
    assert table.partial and 0 < len(table.rows) < table.total == 10
    stored = pyarrow.parquet.read_table(tmp_path / "cut" / "results.parquet")
    assert stored.to_pylist() == table.rows
    assert stored.schema.metadata[b"smartbrake.partial"] == b"true"
    assert f"{len(table.rows)} of 10 runs" in (tmp_path / "cut" / "PARTIAL").read_text()
    assert "interrupted: partial results" in table.describe()
    assert not (tmp_path / "cut" / "worst_case.png").exists()


def test_per_run_reports_only_on_request(engine, fmus: dict[str, Path], tmp_path: Path) -> None:
    scenario = load(GRID)
    table = run_sweep(scenario, tmp_path / "plain", engine=engine, fmus=fmus, plots=False)
    assert not (tmp_path / "plain" / "runs").exists()
    table = run_sweep(scenario, tmp_path / "all", engine=engine, fmus=fmus, plots=False, reports=True)
    folders = sorted((tmp_path / "all" / "runs").iterdir())
    assert [f.name for f in folders] == [f"run_{i:05d}" for i in range(6)]
    for row, folder in zip(table.rows, folders, strict=True):
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["verdict"] == row["verdict"]
        assert (folder / "timeseries.csv").is_file() and not (folder / "timeseries.mf4").exists(), folder


def test_the_cli_writes_mf4_on_request_and_draws_no_figure_in_the_client(fmus: dict[str, Path], tmp_path: Path) -> None:
    """``smartbrake sweep --mf4``: the worst case's and every requested run's MF4 hold the CSV's
    columns; matplotlib (and distributed) are never imported by the client, the workers draw."""
    from asammdf import MDF

    path = tmp_path / "grid.toml"
    path.write_text(GRID, encoding="utf-8")
    fmu_dir = tmp_path / "fmu"
    fmu_dir.mkdir()
    for name, fmu in fmus.items():
        (fmu_dir / f"{name}.fmu").write_bytes(fmu.read_bytes())
    code = ("import sys; from smartbrake.cli import main; rc = main(sys.argv[1:]); "
            "print('client imported:', sorted(m for m in ('matplotlib', 'distributed') if m in sys.modules)); "
            "sys.exit(rc)")
    done = subprocess.run([sys.executable, "-c", code, "sweep", str(path), "--workers", "2", "--mf4", "--reports",
                           "--fmu-dir", str(fmu_dir), "-o", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 1, done.stderr  # 4 of the 6 plants fail by design
    assert "client imported: []" in done.stdout
    out = tmp_path / "out"
    for folder in (out / "worst_case", out / "runs" / "run_00000"):
        csv = (folder / "timeseries.csv").read_text().splitlines()
        with MDF(folder / "timeseries.mf4") as mdf:
            names = {name for name in mdf.channels_db if name not in ("time", "t")}
            column = mdf.get("plant.p_c")
        assert names >= {"plant.p_c", "controller.u_v"}
        assert len(column.samples) == len(csv) - 1
        assert float(csv[-1].split(",")[csv[0].split(",").index("plant.p_c [Pa]")]) == pytest.approx(
            column.samples[-1], rel=1e-9)  # the CSV keeps 10 digits
    assert "timeseries.mf4" in (out / "worst_case" / "report.html").read_text()
    assert (out / "worst_case.png").is_file() and all((out / "worst_case" / p).is_file() for p in PLOTS)


DESIGNED = scenario_text("designed").replace("mode = 0", "mode = 1\n\n[controller.design]\nk_pc = \"40 1/s\"\n"
                                             "q_pc = 5").replace(
    '[inputs.u_v]\nkind = "steps"\ninitial = "7 V"\nsteps = [["0.2 s", "9 V"]]',
    '[inputs.p_ref]\nkind = "steps"\nsteps = [["0.2 s", "0.7 MPa"]]')


def test_a_runner_computes_each_design_once_and_runs_it_as_a_fresh_runner_would(fmus: dict[str, Path]) -> None:
    """The runner keeps the design of each design source and overrides (a sweep that varies no
    design input designs once); a kept design gives the rows and the summary a fresh runner gives."""
    from smartbrake.scenarios.runner import Overrides, Runner

    scenario = load(DESIGNED)
    weights = [0.1, 0.2, 0.1, 0.2]
    kept = Runner(fmus=fmus)
    outcomes = [kept.run(scenario, overrides=Overrides(design={"r": r})) for r in weights]
    assert len(kept._designs) == 2
    for r, outcome in zip(weights, outcomes):
        fresh = Runner(fmus=fmus).run(scenario, overrides=Overrides(design={"r": r}))
        assert outcome.verdict == fresh.verdict == "pass", fresh.checks
        assert outcome.result.data.tobytes() == fresh.result.data.tobytes()
        assert outcome.design == fresh.design
        assert outcome.design["source"].endswith(f"with r = {r:g}")
    # the two weights are two designs: different gains, different rows
    assert outcomes[0].design != outcomes[1].design
    assert outcomes[0].result.data.tobytes() != outcomes[1].result.data.tobytes()


@pytest.mark.parametrize(("column", "unit"), [
    ("plant.k_pc", "1/s"), ("plant.k_dc", "Pa/V"), ("plant.w2_amplitude", "Pa"),
    ("plant.w2_order", ""), ("inputs.shaft_speed", "rad/s"), ("controller.K[1]", "V/MPa"),
])
def test_a_swept_column_has_its_variables_unit(column: str, unit: str) -> None:
    # the units of the FMUs' own variable tables (w2_amplitude had none on the sweep's axes)
    assert parameter_unit(column) == unit


def test_a_scheduler_that_is_not_there_is_one_line_and_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    """A bad address, and a port nobody listens on (after Dask's connect timeout, shortened
    here): an InputError naming the address, one line from the command (was distributed's
    traceback and exit 1)."""
    import distributed  # noqa: F401 (registers its config, the connect timeout among it)

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        closed = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    with dask.config.set({"distributed.comm.timeouts.connect": "0.2s"}):
        for address in ("nonsense://x:1", closed):
            with (pytest.raises(InputError, match=f"--scheduler {address}: no Dask scheduler to connect to"),
                  open_engine(scheduler=address)):
                pass
    shipped = Path(__file__).resolve().parents[1] / "scenarios" / "sweep_plant_tolerance.toml"
    assert smartbrake(["sweep", str(shipped), "--scheduler", "nonsense://x:1"]) == 2
    assert capsys.readouterr().err.splitlines()[-1].startswith(
        "smartbrake sweep: --scheduler nonsense://x:1: no Dask scheduler to connect to (unknown address scheme")
