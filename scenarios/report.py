"""What a scenario run leaves behind: data files, plots, a summary and HTML, and JUnit XML.

Per scenario, in its own folder::

    timeseries.csv     every column; header "name [unit]"
    timeseries.mf4     on request (``--mf4``): the same in ASAM MDF 4 (asammdf), each channel
                       with its unit
    can.blf            the CAN traffic (rig runs only)
    summary.json       verdict, every check and metric, parameters, FMU checksums, design
    pressures.png      reference and pressures (failed check windows shaded)
    valve.png          valve voltage
    estimates.png      estimator outputs against the measured pressures, w1 estimate
    disturbance.png    w2 and its estimate, shaft speed
    report.html        all of the above on one page

Per invocation: ``index.html`` (one row per scenario) and, when asked, a JUnit XML file
with one test case per check (a scenario that could not run is one test case with an
error).
"""

from __future__ import annotations

import html
import importlib.util
import json
import math
import os
import re
import time
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import datetime, UTC
from pathlib import Path
from typing import Any

import numpy as np

from smartbrake.errors import InputError
from smartbrake.units import CONVERTED_UNITS, format_quantity

from .checks import CheckResult
from .plots import plot_outcome
from .runner import Outcome

__all__ = ["ScenarioReport", "write_scenario_report", "require_mf4", "MF4_HELP", "write_index", "write_junit",
           "write_links_page", "folder_name", "format_value"]

CSV_NAME = "timeseries.csv"
MF4_NAME = "timeseries.mf4"
CAN_LOG_NAME = "can.blf"
SUMMARY_NAME = "summary.json"
HTML_NAME = "report.html"
INDEX_NAME = "index.html"

def folder_name(name: str, taken: set[str]) -> str:
    """A file-system-safe folder name for a scenario, unique among ``taken`` (which it joins)."""
    base = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-.") or "scenario"
    candidate, n = base, 2
    while candidate in taken:
        candidate, n = f"{base}-{n}", n + 1
    taken.add(candidate)
    return candidate


def format_value(value: float | None, unit: str) -> str:
    """A value for people, 4 significant digits with an SI prefix: ``27.3 kPa``, ``690 ms``, ``412 rpm``."""
    if value is None:
        return ""
    if not math.isfinite(value):
        return f"{value} {unit}".strip() if unit not in CONVERTED_UNITS else str(value)
    return format_quantity(value, unit)


def describe_check(check: CheckResult) -> str:
    """One line: ``name: metric of signal = value, bound [min, max]: passed/FAILED``."""
    low, high = check.bound
    bound = " and ".join(
        part for part in (f">= {format_value(low, check.unit)}" if low is not None else "",
                          f"<= {format_value(high, check.unit)}" if high is not None else "") if part
    )
    text = (f"{check.name}: {check.metric} of {check.signal} over [{check.window[0]:g}, {check.window[1]:g}] s "
            f"= {format_value(check.value, check.unit)}, must be {bound}")
    if check.message:
        text += f" ({check.message})"
    return text


# ---------------------------------------------------------------------------- data files
#: The help text of every verb's ``--mf4``.
MF4_HELP = "also write timeseries.mf4 (ASAM MDF 4) beside each report's timeseries.csv"


def require_mf4() -> None:
    """Raise InputError unless asammdf (the ``mf4`` extra) can be imported: checked before a
    run with ``--mf4`` writes anything, without importing it (it is heavy)."""
    try:
        found = importlib.util.find_spec("asammdf") is not None
    except ValueError:  # sys.modules["asammdf"] is None: blocked
        found = False
    if not found:
        raise InputError("--mf4: needs asammdf; pip install 'smartbrake[mf4]'")


def _write_mf4(result: Any, path: Path) -> None:
    from asammdf import MDF, Signal  # optional and heavy (pandas, pyarrow): only on request

    time = np.asarray(result.data["time"], dtype=np.float64)
    signals = [
        Signal(samples=np.asarray(result.data[column], dtype=np.float64), timestamps=time, name=column,
               unit=result.units.get(column, ""))
        for column in result.columns if column != "time"
    ]
    mdf = MDF(version="4.10")
    try:
        mdf.append(signals, comment="smartbrake scenario run")
        # written beside and renamed: a failed write leaves no half-written timeseries.mf4
        written = mdf.save(path.with_name(f".{path.stem}.part{path.suffix}"), overwrite=True)
    finally:
        mdf.close()
    os.replace(written, path)


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    return value


def summary(outcome: Outcome) -> dict[str, Any]:
    """The content of ``summary.json``."""
    scenario = outcome.scenario
    return _jsonable({
        "scenario": scenario.name,
        "description": scenario.description.strip(),
        "file": str(outcome.source) if outcome.source else None,
        "target": outcome.target,
        "verdict": outcome.verdict,
        "error": outcome.error,
        "duration_s": scenario.duration,
        "communication_step_s": scenario.communication_step,
        "elapsed_s": round(outcome.elapsed, 4),
        "rows": 0 if outcome.result is None else len(outcome.result.data),
        "checks": [check.to_dict() for check in outcome.checks],
        "metrics": {check.name: {"metric": check.metric, "signal": check.signal, "value": check.value,
                                 "unit": check.unit} for check in outcome.checks},
        "passed": sum(check.passed for check in outcome.checks),
        "failed": sum(not check.passed for check in outcome.checks),
        "plant_parameters": outcome.plant_parameters,
        "controller_parameters": outcome.controller_parameters,
        "fmus": {slot: {"path": str(f.path), "sha256": f.sha256} for slot, f in outcome.fmus.items()},
        "design": outcome.design,
        "rig_health": outcome.rig_health,
        "timing": outcome.timing_summary(),
        "fmu_log": outcome.fmu_log,
        "notes": outcome.notes,
    })


# ---------------------------------------------------------------------------- HTML
_STYLE = """body{font-family:sans-serif;margin:2em;max-width:70em}table{border-collapse:collapse}
td,th{border:1px solid #ccc;padding:.25em .6em;text-align:left}.pass{color:#176c2b;font-weight:bold}
.fail{color:#b00020;font-weight:bold}.error{color:#8a4b00;font-weight:bold}img{max-width:100%}
code{font-size:90%}"""


def _page(title: str, body: str) -> str:
    return (f"<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{html.escape(title)}</title>"
            f"<style>{_STYLE}</style></head><body>\n{body}\n</body></html>\n")


def _verdict(verdict: str) -> str:
    return f'<span class="{verdict}">{verdict.upper()}</span>'


def _bound(check: CheckResult) -> str:
    low, high = check.bound
    return " and ".join(part for part in (f"≥ {format_value(low, check.unit)}" if low is not None else "",
                                          f"≤ {format_value(high, check.unit)}" if high is not None else "") if part)


def _scenario_html(outcome: Outcome, files: Sequence[str], plots: Sequence[str]) -> str:
    e = html.escape
    s = outcome.scenario
    rows = "\n".join(
        f"<tr><td>{number}</td><td>{e(c.name)}</td><td>{e(c.metric)}</td><td><code>{e(c.signal)}</code></td>"
        f"<td>{c.window[0]:g} - {c.window[1]:g} s</td><td>{e(format_value(c.value, c.unit))}</td>"
        f"<td>{e(_bound(c))}</td><td>{_verdict('pass' if c.passed else 'fail')}"
        f"{' ' + e(c.message) if c.message else ''}</td></tr>"
        for number, c in enumerate(outcome.checks, start=1)
    )
    parts = [
        f"<h1>{e(s.name)} {_verdict(outcome.verdict)}</h1>",
        f"<p>{e(s.description.strip())}</p>" if s.description.strip() else "",
        f"<p>Target <b>{e(outcome.target)}</b>, {s.duration:g} s at a {s.communication_step * 1e3:g} ms step, "
        f"run in {outcome.elapsed:.2f} s. Scenario file: <code>{e(str(outcome.source or ''))}</code>.</p>",
        f"<p>Timing: <b>{e(outcome.timing_text())}</b>.</p>",
        f'<p class="error">Error: {e(outcome.error)}</p>' if outcome.error else "",
        "".join(f"<p><b>Note:</b> {e(line)}</p>" for line in outcome.notes),
        ("<h2>FMU log</h2><p>What the FMUs logged at Warning or worse, once per message:</p><ul>"
         + "".join(f"<li><code>{e(line)}</code></li>" for line in outcome.fmu_log) + "</ul>") if outcome.fmu_log else "",
        "<h2>Checks</h2>" if outcome.checks else "",
        ("<p>The number of a check marks its window on the plots.</p>"
         "<table><tr><th>#</th><th>check</th><th>metric</th><th>signal</th><th>window</th><th>value</th>"
         f"<th>bound</th><th>verdict</th></tr>\n{rows}</table>") if outcome.checks else "",
        "<h2>Plots</h2>" if plots else "",
        *(f'<p><img src="{e(p)}" alt="{e(p)}"></p>' for p in plots),
        "<h2>Files</h2><ul>" + "".join(f'<li><a href="{e(f)}">{e(f)}</a></li>' for f in files) + "</ul>",
        "<h2>FMUs</h2><table><tr><th>slot</th><th>file</th><th>SHA-256</th></tr>"
        + "".join(f"<tr><td>{e(k)}</td><td><code>{e(str(v.path))}</code></td><td><code>{v.sha256}</code></td></tr>"
                  for k, v in outcome.fmus.items()) + "</table>",
        f"<h2>Design</h2><p>{e(str(outcome.design.get('source', '')))}</p>",
        f"<pre>{e(json.dumps(_jsonable({k: outcome.design.get(k) for k in ('inputs', 'K', 'N_bar')}), indent=1))}</pre>"
        if outcome.design else "",
        "<h2>Parameters</h2><pre>"
        f"{e(json.dumps(_jsonable({'plant': outcome.plant_parameters, 'controller': outcome.controller_parameters}), indent=1))}</pre>",
    ]
    if outcome.rig_health is not None:
        parts.append(f"<h2>Rig health</h2><pre>{e(json.dumps(_jsonable(outcome.rig_health), indent=1))}</pre>")
    return _page(s.name, "\n".join(p for p in parts if p))


@dataclass(frozen=True)
class ScenarioReport:
    """The files written for one outcome (paths relative to ``folder``)."""

    outcome: Outcome
    folder: Path
    files: tuple[str, ...]

    @property
    def html(self) -> Path:
        return self.folder / HTML_NAME


def write_running_summary(scenario: Any, source: Path | None, folder: Path) -> Path:
    """Write ``summary.json`` with the verdict ``"running"`` before a run starts.

    The report overwrites it when the run ends; a run killed outright (SIGKILL) leaves
    this one, which says truthfully that the run never finished, next to its streamed
    ``timeseries.csv`` and ``can.blf``.
    """
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / SUMMARY_NAME
    path.write_text(json.dumps(_jsonable({
        "scenario": scenario.name, "file": str(source) if source else None, "verdict": "running",
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "duration_s": scenario.duration, "communication_step_s": scenario.communication_step,
    }), indent=2) + "\n", encoding="utf-8")
    return path


def write_scenario_report(outcome: Outcome, folder: Path, *, plots: bool = True, mf4: bool = False,
                          linked: Sequence[str] = ()) -> ScenarioReport:
    """Write every file of one scenario run into ``folder`` (created).

    A run that failed before recording anything gets a summary and a page only. The
    CAN log (``can.blf``) is expected in ``folder`` already (the runner writes it there).
    ``mf4`` writes ``timeseries.mf4`` beside ``timeseries.csv``; ``linked`` names figures
    that are drawn into ``folder`` elsewhere (a sweep's workers), shown on the page.
    """
    folder.mkdir(parents=True, exist_ok=True)
    files: list[str] = []
    made: list[str] = list(linked)
    result = outcome.result
    if result is not None and len(result.data):
        result.to_csv(folder / CSV_NAME)
        files.append(CSV_NAME)
        if mf4:
            _write_mf4(result, folder / MF4_NAME)
            files.append(MF4_NAME)
        if plots:
            made += plot_outcome(outcome, folder)
    if (folder / CAN_LOG_NAME).is_file():
        files.append(CAN_LOG_NAME)
    (folder / SUMMARY_NAME).write_text(json.dumps(summary(outcome), indent=2) + "\n", encoding="utf-8")
    files.append(SUMMARY_NAME)
    (folder / HTML_NAME).write_text(_scenario_html(outcome, files, made), encoding="utf-8")
    return ScenarioReport(outcome, folder, (*files, *made, HTML_NAME))


def write_index(reports: Sequence[ScenarioReport], out_dir: Path) -> Path:
    """Write ``out_dir/index.html``: one row per scenario with its verdict and a link to its page."""
    e = html.escape
    rows = []
    for report in reports:
        o = report.outcome
        link = report.html.relative_to(out_dir).as_posix()
        detail = e(o.error) if o.error else "; ".join(e(c.name) for c in o.failed)
        rows.append(
            f'<tr><td><a href="{e(link)}">{e(o.scenario.name)}</a></td><td>{e(o.target)}</td>'
            f"<td>{_verdict(o.verdict)}</td><td>{sum(c.passed for c in o.checks)}/{len(o.checks)}</td>"
            f"<td>{e(o.timing_text())}</td><td>{o.elapsed:.2f} s</td><td>{detail}</td></tr>"
        )
    counts = {v: sum(r.outcome.verdict == v for r in reports) for v in ("pass", "fail", "error", "interrupted")}
    body = (
        "<h1>smartbrake scenario runs</h1>"
        f"<p>{len(reports)} scenarios: {counts['pass']} passed, {counts['fail']} failed, {counts['error']} errors.</p>"
        "<table><tr><th>scenario</th><th>target</th><th>verdict</th><th>checks passed</th><th>timing</th><th>run time</th>"
        "<th>failed checks / error</th></tr>\n" + "\n".join(rows) + "</table>"
    )
    path = out_dir / INDEX_NAME
    path.write_text(_page("smartbrake scenario runs", body), encoding="utf-8")
    return path


def write_links_page(path: Path, title: str, intro: str, links: Sequence[tuple[str, Path, str]]) -> Path:
    """Write a page of links: one row per ``(label, file, what it is)``; images are shown inline.

    Links are relative to the page; a file that does not exist is listed as missing,
    never linked.
    """
    e = html.escape
    rows = []
    for label, target, what in links:
        if not target.exists():
            rows.append(f"<li>{e(label)}: <i>missing</i> ({e(what)})</li>")
            continue
        href = Path(os.path.relpath(target, path.parent)).as_posix()
        row = f'<li><a href="{e(href)}">{e(label)}</a>: {e(what)}'
        if target.suffix == ".png":
            row += f'<br><img src="{e(href)}" alt="{e(label)}">'
        rows.append(row + "</li>")
    body = f"<h1>{e(title)}</h1><p>{e(intro)}</p><ul>\n" + "\n".join(rows) + "</ul>"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(_page(title, body), encoding="utf-8")
    return path


def write_junit(outcomes: Sequence[Outcome], path: Path) -> Path:
    """Write JUnit XML: a test suite per scenario, a test case per check.

    A suite's ``timestamp`` is when its run started (UTC, ISO 8601), its ``time`` the run's
    wall-clock seconds with its checks; a case's ``time`` is its check's evaluation. The
    suite's properties hold the target and the timing (mode, and in real time the
    measured wake-up lateness, overruns and missed periods).
    """
    suites = ET.Element("testsuites", name="smartbrake")
    totals = {"tests": 0, "failures": 0, "errors": 0}
    for outcome in outcomes:
        name = outcome.scenario.name
        started = datetime.fromtimestamp(outcome.started_at, tz=UTC).isoformat(timespec="seconds")
        suite = ET.SubElement(suites, "testsuite", name=name, timestamp=started,
                              time=f"{outcome.elapsed + sum(outcome.check_seconds):.3f}")
        properties = ET.SubElement(suite, "properties")
        for key, value in {"target": outcome.target, **outcome.timing_summary()}.items():
            ET.SubElement(properties, "property", name=f"timing.{key}" if key != "target" else key,
                          value=str(value))
        counts = {"tests": 0, "failures": 0, "errors": 0}
        if outcome.error:
            case = ET.SubElement(suite, "testcase", classname=name, name="run", time=f"{outcome.elapsed:.3f}")
            ET.SubElement(case, "error", message=outcome.error, type="error").text = outcome.error
            counts["tests"] += 1
            counts["errors"] += 1
        for check, took in zip(outcome.checks, outcome.check_seconds, strict=True):
            case = ET.SubElement(suite, "testcase", classname=name, name=check.name, time=f"{took:.6f}")
            counts["tests"] += 1
            if not check.passed:
                text = describe_check(check)
                ET.SubElement(case, "failure", message=text, type="check").text = text
                counts["failures"] += 1
        if outcome.source is not None:
            suite.set("file", str(outcome.source))
        for key, value in counts.items():
            suite.set(key, str(value))
            totals[key] += value
    for key, value in totals.items():
        suites.set(key, str(value))
    path.parent.mkdir(parents=True, exist_ok=True)
    ET.ElementTree(suites).write(path, encoding="utf-8", xml_declaration=True)
    return path
