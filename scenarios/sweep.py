"""Parameter sweeps on Dask: a scenario's ``[sweep]`` table, one run per parameter point.

:func:`sweep_runs` expands the table into runs, on the client and before anything is
sent anywhere, so the runs (and their results) depend on the scenario and the seed only,
never on the number of workers or the order they finish in:

- ``method = "grid"``: every combination of the listed values, the first axis slowest;
- ``method = "monte_carlo"``: ``samples`` draws, one numpy ``default_rng(seed)`` stream,
  the axes drawn one after the other (``samples`` values each).

The axes are in a fixed order, whatever the order in the file: plant parameters, then
controller parameters, design inputs and inputs, each in the order of its table (the
FMU's variable table for the FMU parameters).

:func:`run_sweep` runs them in chunks on Dask (:mod:`.sweep_engine`): its process scheduler
on a local pool of pre-warmed worker processes by default, or the cluster at ``scheduler``.
The FMUs travel with the tasks (on a cluster: scattered once to every worker), so a remote
cluster needs no shared file system. The results come back as a :class:`SweepTable` (one
row per run: the swept values, every check's value and verdict, the run's verdict),
written as ``results.parquet`` and ``results.csv``, with summary plots: ``worst_case.png``
(and a full report of the worst run in ``worst_case/``) and ``<check name>.png``, each
check's value against each parameter. The workers draw them (:func:`worst_case_part`,
:func:`check_figure`: a task per figure) and send the files back; the client never
imports matplotlib.
"""

from __future__ import annotations

import hashlib
import itertools
import logging
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.errors import InputError
from smartbrake.tempdirs import TempFolder

from .plots import PLOTS, parameter_unit, plot_outcome, plot_sweep_checks, plot_worst_case
from .report import HTML_NAME, format_value, write_scenario_report
from .runner import CONTROLLER_MODEL, PLANT_MODEL, Outcome, Overrides, Runner
from .schema import Choice, GridSweep, Normal, Scenario, Uniform
from .sweep_engine import Engine, Task, open_engine

__all__ = ["SweepRun", "SweepTable", "SweepInterrupted", "sweep_runs", "run_sweep", "run_chunk", "worst_case_part",
           "check_figure", "local_cluster"]

#: Columns every results table has besides the swept parameters and the checks.
RUN, VERDICT, ERROR = "run", "verdict", "error"


@dataclass(frozen=True)
class SweepRun:
    """One point of a sweep: its index and the values it sets (column -> SI value)."""

    index: int
    values: Mapping[str, float]

    def overrides(self) -> Overrides:
        """The values by target, for :meth:`Runner.run`."""
        by_target: dict[str, dict[str, float]] = {"plant": {}, "controller": {}, "design": {}, "inputs": {}}
        for column, value in self.values.items():
            target, _, name = column.partition(".")
            by_target[target][name] = value
        return Overrides(**by_target)


def _draw(distribution: Any, rng: np.random.Generator, n: int) -> np.ndarray:
    if isinstance(distribution, Uniform):
        return rng.uniform(distribution.low, distribution.high, n)
    if isinstance(distribution, Normal):
        return rng.normal(distribution.mean, distribution.std, n)
    if isinstance(distribution, Choice):
        return np.asarray(distribution.values, dtype=np.float64)[rng.integers(0, len(distribution.values), n)]
    raise AssertionError(f"no sampler for {type(distribution).__name__}")


def sweep_runs(scenario: Scenario) -> list[SweepRun]:
    """Every run of the scenario's sweep, in run order.

    Raises
    ------
    InputError
        If the scenario has no ``[sweep]``.
    """
    sweep = scenario.sweep
    if sweep is None:
        raise InputError(f"scenario {scenario.name!r} has no [sweep] table")
    axes = {f"{target}.{name}": axis for (target, name), axis in sweep.axes().items()}
    columns = list(axes)
    if isinstance(sweep, GridSweep):
        points = itertools.product(*(axes[c] for c in columns))
        return [SweepRun(i, dict(zip(columns, map(float, point)))) for i, point in enumerate(points)]
    rng = np.random.default_rng(sweep.seed)
    draws = {c: _draw(axes[c], rng, sweep.samples) for c in columns}
    return [SweepRun(i, {c: float(draws[c][i]) for c in columns}) for i in range(sweep.samples)]


# ---------------------------------------------------------------------------- worker side
_RUNNERS: dict[tuple[object, ...], Runner] = {}
#: What a worker sends back of the files it wrote: path (relative to the sweep's folder) -> content.
Files = dict[str, bytes]
#: The worst case's folder and figure in the sweep's folder.
WORST_CASE, WORST_CASE_PLOT = "worst_case", "worst_case.png"


@cache
def _worker_folder() -> TempFolder:
    """This worker process's folder for the FMUs it receives (removed when the process ends)."""
    return TempFolder("sweep")


def _fmu_on_disk(data: bytes) -> Path:
    """Write an FMU this worker received to its folder (by SHA-256), once."""
    path = _worker_folder().path / f"{hashlib.sha256(data).hexdigest()}.fmu"
    if not path.is_file():  # written whole, then renamed: another thread of the worker may read it
        part = path.with_name(f"{path.name}.{threading.get_ident()}.part")
        part.write_bytes(data)
        part.replace(path)
    return path


def _runner(fmus: Mapping[str, bytes], keep_loaded: bool = True) -> Runner:
    """This worker's :class:`Runner` of these FMUs (made once)."""
    key = (keep_loaded, *sorted(hashlib.sha256(data).hexdigest() for data in fmus.values()))
    runner = _RUNNERS.get(key)
    if runner is None:
        runner = _RUNNERS[key] = Runner(fmus={name: _fmu_on_disk(data) for name, data in fmus.items()},
                                        keep_loaded=keep_loaded)
    return runner


def _row(run: SweepRun, outcome: Outcome) -> dict[str, Any]:
    row: dict[str, Any] = {RUN: run.index, **run.values}
    for index, check in enumerate(outcome.scenario.checks):
        result = outcome.checks[index] if outcome.checks else None
        row[check.name] = result.value if result is not None else math.nan
        row[f"{check.name} passed"] = bool(result.passed) if result is not None else False
    row[VERDICT] = outcome.verdict
    row[ERROR] = outcome.error
    return row


def run_chunk(scenario: Scenario, runs: Sequence[SweepRun], fmus: Mapping[str, bytes], *,
              keep_loaded: bool = True, reports: str | None = None, mf4: bool = False) -> list[dict[str, Any]]:
    """Run some points of a sweep (on a worker); one results row each.

    ``fmus`` holds the FMU files' bytes by model identifier; each worker keeps one
    :class:`Runner` per set of FMUs, which with ``keep_loaded`` keeps one instance per FMU,
    loaded once and reset with ``fmi2Reset`` between runs (the rows are bit-identical to
    fresh instances'; ``keep_loaded=False`` loads fresh ones for every run). With
    ``reports`` (a folder the worker can write), each run's full report goes to
    ``<reports>/run_<index>`` (without plots; with ``timeseries.mf4`` if ``mf4``).
    """
    runner = _runner(fmus, keep_loaded)
    rows = []
    for run in runs:
        outcome = runner.run(scenario, overrides=run.overrides())
        if reports is not None:
            write_scenario_report(outcome, Path(reports) / f"run_{run.index:05d}", plots=False, mf4=mf4)
        rows.append(_row(run, outcome))
    return rows


def _files(folder: Path) -> Files:
    return {path.relative_to(folder).as_posix(): path.read_bytes() for path in sorted(folder.rglob("*"))
            if path.is_file()}


def worst_case_part(scenario: Scenario, run: SweepRun, fmus: Mapping[str, bytes], part: str, *,
                    source: Path | None = None, label: str = "", mf4: bool = False) -> Files:
    """One part of the worst case's files, from a run of it on this worker (as cheap as a sweep run).

    ``part`` is ``"report"`` (``worst_case/``: data, summary and page, which links the
    figures), one of :data:`~.plots.PLOTS` (that figure in ``worst_case/``) or
    :data:`WORST_CASE_PLOT` (``worst_case.png``, labelled ``label``); a run that recorded
    nothing has no figures. The parts are drawn on the workers at once, each its own task.
    """
    outcome = _runner(fmus).run(scenario, source, overrides=run.overrides())
    recorded = outcome.result is not None and len(outcome.result.data) > 0
    with TempFolder("figures") as folder:
        (folder / WORST_CASE).mkdir()
        if part == "report":
            write_scenario_report(outcome, folder / WORST_CASE, plots=False, mf4=mf4, linked=PLOTS if recorded else ())
        elif recorded and part == WORST_CASE_PLOT:
            plot_worst_case(outcome, label, folder)
        elif recorded:
            plot_outcome(outcome, folder / WORST_CASE, figures=(part,))
        return _files(folder)


def check_figure(scenario: Scenario, rows: Sequence[Mapping[str, Any]], parameters: Sequence[str],
                 index: int) -> Files:
    """The figure of the sweep's check number ``index`` (see :func:`~.plots.plot_sweep_checks`), drawn on a worker."""
    with TempFolder("figures") as folder:
        plot_sweep_checks(scenario, rows, parameters, folder, only=(index,))
        return _files(folder)


# ---------------------------------------------------------------------------- the table
@dataclass
class SweepTable:
    """The results of a sweep: one row per run, in run order.

    Attributes
    ----------
    scenario : Scenario
    rows : list of dict
        ``run``, the swept values (``plant.k_pc``, ...), per check its value (column: the
        check's name) and ``"<name> passed"``, then ``verdict`` and ``error``.
    parameters : list of str
        The swept columns.
    elapsed : float
        Wall-clock seconds of the runs (from their submission, after the cluster's start).
    workers : int
    total : int
        The runs of the sweep; more than ``len(rows)`` when it was interrupted.
    """

    scenario: Scenario
    rows: list[dict[str, Any]]
    parameters: list[str]
    elapsed: float = 0.0
    workers: int = 0
    files: list[Path] = field(default_factory=list)
    total: int = -1

    def __post_init__(self) -> None:
        if self.total < 0:
            self.total = len(self.rows)

    @property
    def partial(self) -> bool:
        """Whether some runs did not finish (the sweep was interrupted)."""
        return len(self.rows) < self.total

    @property
    def failed(self) -> int:
        """Runs that did not pass (a failed check or an error)."""
        return sum(row[VERDICT] != "pass" for row in self.rows)

    def to_arrow(self) -> Any:
        """The rows as an Arrow table; its schema metadata says whether it is partial."""
        import pyarrow as pa

        table = pa.Table.from_pylist(self.rows)
        return table.replace_schema_metadata({"smartbrake.partial": str(self.partial).lower(),
                                              "smartbrake.runs": str(self.total)})


    def worst(self) -> dict[str, Any] | None:
        """The run furthest outside a bound (an error counts as infinitely far); None if empty.

        The distance of a check is its excess over the bound in units of the bound's
        magnitude (1 for a zero bound); negative inside the bounds.
        """
        def score(row: dict[str, Any]) -> float:
            if row[VERDICT] == "error":
                return math.inf
            worst = -math.inf
            for check in self.scenario.checks:
                value = row[check.name]
                if not math.isfinite(value):
                    return math.inf
                for bound, sign in ((check.max, 1.0), (check.min, -1.0)):
                    if bound is not None:
                        worst = max(worst, sign * (value - bound) / (abs(bound) or 1.0))
            return worst

        return max(self.rows, key=lambda row: (score(row), -row[RUN])) if self.rows else None

    def describe(self) -> str:
        """A few lines for the terminal."""
        n = len(self.rows)
        rate = n / self.elapsed if self.elapsed > 0 else math.nan
        lines = [f"{self.scenario.name}: {n} runs on {self.workers} workers in {self.elapsed:.1f} s "
                 f"({rate:.1f} runs/s): {n - self.failed} passed, {self.failed} failed"]
        if self.partial:
            lines.append(f"interrupted: partial results, {n} of {self.total} runs finished")
        worst = self.worst()
        if worst is not None:
            values = ", ".join(f"{p} = {worst[p]:.4g}" for p in self.parameters)
            lines.append(f"worst case: run {worst[RUN]} ({values}): {worst[VERDICT]}")
        lines += [f"wrote {path}" for path in self.files]
        return "\n".join(lines)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during a sweep, after the finished runs were written (``table.partial`` is true)."""

    def __init__(self, table: SweepTable) -> None:
        super().__init__(f"sweep interrupted after {len(table.rows)} of {table.total} runs")
        self.table = table


# ---------------------------------------------------------------------------- the client side
def local_cluster(workers: int | None = None, folder: Path | None = None) -> Any:
    """A Dask ``LocalCluster``: worker processes with one thread each, on the loopback interface only.

    The workers start from a fork server where the platform has one (a clean single-threaded
    process), never by forking this process: a fork of a process with threads (a Dask client,
    a CAN bus, a test runner) can inherit a lock that some thread held, and the worker then
    hangs for ever (seen in the test suite).

    With ``folder``, Dask's scratch space and the workers' temporary folder (``TMPDIR``) are
    inside it, so that removing it after the cluster closed removes all that the workers
    wrote, also where a worker was killed and could not clean up.
    """
    import dask
    from distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    # workers that start slowly on a loaded machine are not lost: 120 s (Dask: 30 s) only bounds a hang
    inside = {"temporary-directory": str(folder)} if folder else {}
    with dask.config.set({"distributed.worker.multiprocessing-method": method,
                          "distributed.comm.timeouts.connect": "120s", **inside}):
        where: dict[str, Any] = {"local_directory": str(folder), "env": {"TMPDIR": str(folder)}} if folder else {}
        return LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                            dashboard_address="127.0.0.1:0", silence_logs=logging.ERROR, **where)


def _chunks(runs: list[SweepRun], workers: int) -> list[list[SweepRun]]:
    """About four chunks per worker (for balance), at most 25 runs each (for progress): a
    1000-run sweep on 2 workers is 40 tasks."""
    size = max(1, min(25, math.ceil(len(runs) / (4 * max(1, workers)))))
    return [runs[i:i + size] for i in range(0, len(runs), size)]


def run_sweep(scenario: Scenario, out: Path | None = None, *, source: Path | None = None,
              scheduler: str | None = None, workers: int | None = None, client: Any = None,
              engine: Engine | None = None, fmus: Mapping[str, Path] | None = None, progress: bool = False,
              plots: bool = True, reports: bool = False, mf4: bool = False) -> SweepTable:
    """Run a scenario's sweep on Dask and write its results.

    Parameters
    ----------
    scenario : Scenario
        With a ``[sweep]`` table.
    out : pathlib.Path, optional
        Where ``results.parquet``, ``results.csv`` and the plots go; None writes nothing.
    source : pathlib.Path, optional
        The scenario file (for the worst case's report).
    scheduler : str, optional
        Address of a running Dask scheduler.
    workers : int, optional
        Processes of the local pool (default: the CPU count).
    client : distributed.Client, optional
        A client to use as it is (``scheduler`` and ``workers`` are then ignored).
    engine : LocalEngine or DistributedEngine, optional
        An engine to use as it is (before ``client``; see :mod:`.sweep_engine`).
    fmus : mapping, optional
        Prebuilt FMUs by model identifier; the others come from the FMU cache.
    progress : bool
        A progress bar over the runs (on a terminal only), shown from the start: starting the
        workers, building the FMUs and drawing the figures are its stages.
    plots : bool
        Write the summary plots and the worst case's report, drawn by the workers (a task per
        figure, all at once) from a run of the worst case there.
    reports : bool
        Also write every run's report (data and summary, no plots) into ``out/runs/run_<index>``,
        written by the workers (so a remote cluster needs ``out`` on a shared file system).
        Off by default: the worst case's report is the only per-run output.
    mf4 : bool
        Write the reports' ``timeseries.mf4`` beside ``timeseries.csv`` (off by default).

    Returns
    -------
    SweepTable

    Raises
    ------
    SweepInterrupted
        On Ctrl-C, after the finished runs were written to ``out`` (``results.*`` with the
        schema metadata ``smartbrake.partial = "true"``, and a ``PARTIAL`` note; no plots).
    """
    from tqdm import tqdm

    runs = sweep_runs(scenario)
    # the bar is there from the first second: starting the workers and building the FMUs
    # are its first stages
    with tqdm(total=len(runs), desc=scenario.name, unit="run", disable=None if progress else True,
              leave=False, dynamic_ncols=True) as bar, \
            open_engine(engine=engine, client=client, scheduler=scheduler, workers=workers,
                        status=bar.set_postfix_str) as pool:
        bar.set_postfix_str("building the FMUs")  # while the workers start
        runner = Runner(fmus=fmus)  # the FMUs not given come from the FMU cache
        files = {name: runner.fmu(name).path for name in (PLANT_MODEL, CONTROLLER_MODEL)}
        if scenario.plant.kind == "fmu" and scenario.plant.fmu is not None:
            files[PLANT_MODEL] = scenario.plant.fmu
        if scenario.controller.fmu is not None:
            files[CONTROLLER_MODEL] = scenario.controller.fmu
        blobs = {name: path.read_bytes() for name, path in files.items()}
        rows: list[dict[str, Any]] = []
        started, shared, interrupted = math.nan, None, False
        try:
            bar.set_postfix_str(f"starting {pool.workers} workers")
            pool.ready()
            started = time.perf_counter()
            shared = pool.share(blobs)
            report_dir = str((out / "runs").resolve()) if reports and out is not None else None
            tasks: list[Task] = [(run_chunk, (scenario, chunk, shared), {"reports": report_dir, "mf4": mf4})
                                 for chunk in _chunks(runs, pool.workers)]
            bar.set_postfix_str(f"{pool.workers} workers")

            def finished(_: int, chunk_rows: list[dict[str, Any]]) -> None:
                rows.extend(chunk_rows)
                bar.update(len(chunk_rows))

            pool.run(tasks, finished)
        except KeyboardInterrupt:
            interrupted = True
        elapsed = time.perf_counter() - started if math.isfinite(started) else 0.0
        rows.sort(key=lambda row: row[RUN])
        parameters = list(runs[0].values) if runs else []
        table = SweepTable(scenario, rows, parameters, elapsed, pool.workers, total=len(runs))
        if out is not None:
            bar.set_postfix_str("writing the results")
            table.files = _write(table, out)
            if plots and not interrupted and rows:
                table.files += _draw_figures(table, out, pool, shared, source, mf4, bar)
    if interrupted:
        raise SweepInterrupted(table)
    return table


def _write(table: SweepTable, out: Path) -> list[Path]:
    import pyarrow.csv
    import pyarrow.parquet

    out.mkdir(parents=True, exist_ok=True)
    arrow = table.to_arrow()
    parquet, csv = out / "results.parquet", out / "results.csv"
    pyarrow.parquet.write_table(arrow, parquet)
    pyarrow.csv.write_csv(arrow, csv)
    written = [parquet, csv]
    marker = out / "PARTIAL"
    if table.partial:
        marker.write_text(f"interrupted: {len(table.rows)} of {table.total} runs finished; "
                          f"results.parquet and results.csv hold those\n", encoding="utf-8")
        written.append(marker)
    elif marker.exists():
        marker.unlink()
    return written


def _draw_figures(table: SweepTable, out: Path, pool: Engine, shared: Any, source: Path | None, mf4: bool,
                  bar: Any) -> list[Path]:
    """The check figures and the worst case's files, a task each on the workers; written here."""
    worst = table.worst()
    assert worst is not None
    run = SweepRun(worst[RUN], {p: worst[p] for p in table.parameters})
    values = ", ".join(f"{p} = {format_value(worst[p], parameter_unit(p))}" for p in table.parameters)
    label = f"worst case, run {worst[RUN]} ({values})"
    parts = ("report", *PLOTS, WORST_CASE_PLOT)
    tasks: list[Task] = [(worst_case_part, (table.scenario, run, shared, part),
                          {"source": source, "label": label, "mf4": mf4}) for part in parts]
    tasks += [(check_figure, (table.scenario, table.rows, table.parameters, index), {})
              for index in range(len(table.scenario.checks))]
    drawn: dict[int, Files] = {}

    def finished(index: int, files: Files) -> None:
        drawn[index] = files
        bar.set_postfix_str(f"drawing the figures ({len(drawn)} of {len(tasks)})")

    bar.set_postfix_str(f"drawing the figures (0 of {len(tasks)})")
    pool.run(tasks, finished)
    for files in drawn.values():
        for name, content in files.items():
            (out / name).parent.mkdir(parents=True, exist_ok=True)
            (out / name).write_bytes(content)
    checks = [out / name for index in range(len(parts), len(tasks)) for name in drawn[index]]
    ends = [out / WORST_CASE / HTML_NAME] + ([out / WORST_CASE_PLOT] if drawn[len(parts) - 1] else [])
    return checks + ends
