"""Check that an FMU fits a slot before any binary is loaded.

Third-party engines (libcosimpy, ecospy) crash on an FMU without its binary, and loading
a wrong binary can take the process down, so the master refuses early, in one line that
names the FMU and the problem.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import fmpy
from fmpy.model_description import ModelDescription, ScalarVariable, read_model_description

from smartbrake.errors import FMUError

#: What each slot needs of its FMU: variable name -> causality.
PLANT_CONTRACT: Mapping[str, str] = {
    "u_v": "input", "shaft_speed": "input",
    "p_c": "output", "p_o": "output", "brake_torque": "output", "w2": "output",
}
CONTROLLER_CONTRACT: Mapping[str, str] = {
    "p_ref": "input", "p_c": "input", "p_o": "input", "shaft_speed": "input", "u_v_open_loop": "input",
    "u_v": "output", "p_c_hat": "output", "p_o_hat": "output", "w1_hat": "output",
    "w1_filtered": "output", "w2_hat": "output", "w2_dot_hat": "output",
}


@dataclass(frozen=True)
class CheckedFMU:
    """An FMU that passed :func:`check_fmu`."""

    path: Path
    model_description: ModelDescription
    variables: Mapping[str, ScalarVariable]

    @property
    def identifier(self) -> str:
        return self.model_description.coSimulation.modelIdentifier


def _fmi_version(path: Path) -> str | None:
    """The ``fmiVersion`` attribute of the root element, or None if it cannot be read."""
    try:
        with zipfile.ZipFile(path) as z, z.open("modelDescription.xml") as f:
            for _, element in ET.iterparse(f, events=("start",)):
                return element.get("fmiVersion")
    except (ET.ParseError, KeyError, OSError, zipfile.BadZipFile):
        return None
    return None


def check_fmu(path: str | Path, contract: Mapping[str, str], slot: str) -> CheckedFMU:
    """Refuse an FMU that does not fit ``slot``; return its model description otherwise.

    Checks, in order: the file is a zip archive with only safe member paths, FMI 2.0,
    Co-Simulation, a binary for this platform, and every variable of ``contract`` with
    its causality.

    Raises
    ------
    FMUError
        One line: ``<fmu>: <problem>``.
    """
    path = Path(path)
    where = f"{path} ({slot} slot)"
    if not path.is_file():
        raise FMUError(f"{where}: no such file")
    try:
        with zipfile.ZipFile(path) as z:
            names = z.namelist()
    except zipfile.BadZipFile:
        raise FMUError(f"{where}: not an FMU (not a zip archive)") from None
    for name in names:
        p = PurePosixPath(name.replace("\\", "/"))
        if p.is_absolute() or ".." in p.parts or (p.parts and p.parts[0].endswith(":")):
            raise FMUError(f"{where}: unsafe path {name!r} in the archive")
    if "modelDescription.xml" not in names:
        raise FMUError(f"{where}: no modelDescription.xml")
    version = _fmi_version(path)
    if version is not None and version != "2.0":
        # before fmpy parses the rest: a 1.0 or 3.0 description does not read as 2.0
        raise FMUError(f"{where}: FMI version {version}, the master needs 2.0")
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions for malformed XML
        raise FMUError(f"{where}: unreadable modelDescription.xml: {exc}") from None
    if md.fmiVersion != "2.0":
        raise FMUError(f"{where}: FMI version {md.fmiVersion}, the master needs 2.0")
    if md.coSimulation is None:
        raise FMUError(f"{where}: no Co-Simulation interface")
    binary = f"binaries/{fmpy.platform}/{md.coSimulation.modelIdentifier}{fmpy.sharedLibraryExtension}"
    if binary not in names:
        raise FMUError(f"{where}: no binary for this platform ({binary})")
    variables = {v.name: v for v in md.modelVariables}
    for name, causality in contract.items():
        v = variables.get(name)
        if v is None:
            raise FMUError(f"{where}: missing variable {name!r}")
        if v.causality != causality:
            raise FMUError(f"{where}: variable {name!r} is {v.causality}, the slot needs {causality}")
        if v.type != "Real":
            raise FMUError(f"{where}: variable {name!r} is {v.type}, the slot needs Real")
    return CheckedFMU(path, md, variables)
