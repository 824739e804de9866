"""Build and run ``tests/harness/fmu_loop.c``, the C importer of the portability tests.

The harness is compiled per platform (the native ``cc``, mingw for win64, the aarch64 cross
compiler) and run natively, under ``wine`` or under ``qemu-aarch64``. Its configuration
(GUIDs and value references) is written from the FMUs' ``modelDescription.xml``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
from fmu_harness import TESTS, Instance, description, unpack, vr_map
from smartbrake.fmu_src import build as fmu_build_module

HARNESS = TESTS / "harness"
FMI_HEADERS = Path(__import__("fmpy").__file__).resolve().parent / "c-code"

PLANT_VRS = {"U_V": "u_v", "SHAFT_SPEED": "shaft_speed", "P_C": "p_c", "P_O": "p_o"}
CTRL_VRS = {"P_REF": "p_ref", "P_C": "p_c", "P_O": "p_o", "SHAFT_SPEED": "shaft_speed", "U_V": "u_v"}


def write_config(plant_fmu: Path, ctrl_fmu: Path, dest: Path) -> Path:
    """``loop_config.h`` with the GUIDs and value references of the two FMUs."""
    lines = [f'#define PLANT_GUID "{description(plant_fmu).guid}"',
             f'#define CTRL_GUID "{description(ctrl_fmu).guid}"']
    for prefix, fmu, names in (("PLANT", plant_fmu, PLANT_VRS), ("CTRL", ctrl_fmu, CTRL_VRS)):
        vrs = vr_map(fmu)
        lines += [f"#define VR_{prefix}_{macro} {vrs[name][0]}u" for macro, name in names.items()]
    dest.mkdir(parents=True, exist_ok=True)
    (dest / "loop_config.h").write_text("\n".join(lines) + "\n")
    return dest


def compile_harness(cc: str, config_dir: Path, out: Path, extra: list[str] | None = None,
                    objects: list[Path] | None = None, fmi_version: int = 2) -> Path:
    """Compile the harness with ``cc`` (warnings are errors) as an FMI 2.0 or 3.0 importer;
    ``objects`` are linked in."""
    extra = [*(extra or []), *(["-DFMU_LOOP_FMI3"] if fmi_version == 3 else [])]
    libs = ["-lm"] if objects else [] if "mingw" in cc else ["-ldl"]
    cmd = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "-I", str(config_dir),
           "-isystem", str(FMI_HEADERS), *(extra or []), str(HARNESS / "fmu_loop.c"),
           *(str(o) for o in objects or []), "-o", str(out), *libs]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return out


def run(cmd: list[str], env: dict[str, str] | None = None, cwd: Path | None = None,
        timeout: float = 600) -> np.ndarray:
    """Run the harness; the trajectory as rows ``t, p_c, p_o, u_v``."""
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True, timeout=timeout, cwd=cwd,
                          env={**os.environ, **(env or {})})
    assert proc.returncode == 0, f"{cmd}: exit {proc.returncode}\n{proc.stderr[-2000:]}"
    rows = np.array([[float(x) for x in line.split()] for line in proc.stdout.splitlines() if line.strip()])
    assert rows.shape == (2001, 4), (rows.shape, proc.stdout[:500], proc.stderr[-2000:])
    return rows


def static_objects(model: str, tmp: Path, extra: tuple[str, ...] = ()) -> list[Path]:
    """One model's C files compiled for the native target with ``extra`` flags into object
    files in ``tmp`` (warnings are errors), to link into a harness."""
    objects = []
    src = tmp / model
    table = fmu_build_module.write_sources(model, src)
    for f in table.source_files:
        obj = tmp / f"{model}_{Path(f).stem}.o"
        cmd = fmu_build_module.compile_command(src, table, obj, fmu_build_module.native_target(), extra=extra)
        cmd = [a for a in cmd if a != "-shared" and not a.startswith("-l") and not a.endswith(".c")]
        cmd = [*cmd[:cmd.index("-o")], "-c", str(src / f), *cmd[cmd.index("-o"):]]
        proc = subprocess.run(cmd, check=False, capture_output=True, text=True)
        assert proc.returncode == 0, proc.stderr
        objects.append(obj)
    return objects


def binary(fmu: Path, folder: str) -> Path:
    """The binary of one platform folder inside an FMU (unpacked once per process)."""
    found = sorted((unpack(fmu) / "binaries" / folder).glob("*.*"))
    assert found, f"{fmu.name} has no binaries/{folder}"
    return found[0]


def tool(name: str) -> str | None:
    return shutil.which(name)


def fmpy_loop(plant_fmu: Path, ctrl_fmu: Path, closed: bool, instance: type = Instance) -> np.ndarray:
    """The harness's loop, step for step, through fmpy: ``instance`` is fmu_harness.Instance
    (FMI 2.0) or fmi3_harness.Instance3 (FMI 3.0)."""
    rows = []
    with instance(plant_fmu, "CS", "plant") as p, instance(ctrl_fmu, "CS", "controller") as c:
        p.initialize(shaft_speed=10.0, u_v=7.0)
        if closed:
            c.initialize()
        u_v = 7.0
        for k in range(2000):
            t = k * 1e-3
            p_c, p_o = p.get("p_c", "p_o")
            if closed:
                c.set(p_ref=1e6 if t >= 0.1 - 1e-12 else 0.0, p_c=p_c, p_o=p_o, shaft_speed=10.0)
                c.fmu.doStep(t, 1e-3)
                (u_v,) = c.get("u_v")
            else:
                u_v = 9.0 if t >= 0.1 - 1e-12 else 7.0
            rows.append((t, p_c, p_o, u_v))
            p.set(u_v=u_v)
            p.fmu.doStep(t, 1e-3)
        rows.append((2000 * 1e-3, *p.get("p_c", "p_o"), u_v))
    return np.array(rows)
