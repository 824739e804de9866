"""The README and the docs show what the repository does: every shell and Python example runs.

Each Markdown file (``README.md``, ``docs/**/*.md``) is followed as a new user would: its
``sh`` and ``python`` blocks run in order in a fresh copy of the repository's tracked files
(with this checkout's ``.venv`` and the FMUs in ``build/fmu``, as ``make fmus`` leaves them),
one copy per file. Every command must exit as its
comment says (0 unless the comment says ``exits N``) and leave the files it claims: the
folder of ``-o DIR``, the file of ``--junit FILE`` and every path after a ``# ->`` comment.
A block that must not run (``make demo``, a real CAN adapter) is preceded by a
``<!-- not run: why -->`` comment.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCE = re.compile(r"^(?P<indent>[ ]*)(?P<comment><!-- not run: (?P<why>[^>]*?) -->\n(?P=indent))?"
                   r"```(?P<lang>sh|python)\n(?P<body>.*?)^(?P=indent)```$", re.S | re.M)
EXITS = re.compile(r"#.*\bexits (\d+)\b")
WRITES = re.compile(r"#.*?-> (.*)$")


@dataclass(frozen=True)
class Block:
    """One fenced example: where it is, its language, its text, and why it must not run (or "")."""

    document: Path
    line: int
    lang: str
    body: str
    not_run: str

    def __str__(self) -> str:
        return f"{self.document.relative_to(ROOT)}:{self.line}"


def blocks(document: Path) -> list[Block]:
    text = document.read_text(encoding="utf-8")
    return [Block(document, text.count("\n", 0, m.start("body")) + 1, m["lang"], textwrap.dedent(m["body"]),
                  m["why"] or "") for m in FENCE.finditer(text)]


@dataclass(frozen=True)
class Command:
    """One shell command of a block, with the exit code and the files its comment promises."""

    text: str
    exit_code: int
    writes: tuple[str, ...]


def commands(block: Block) -> list[Command]:
    """The block's commands (a trailing backslash continues a line; comment lines are skipped)."""
    out: list[Command] = []
    pending = ""
    for raw in block.body.splitlines():
        line = pending + raw
        if line.rstrip().endswith("\\"):
            pending = line.rstrip()[:-1] + " "
            continue
        pending = ""
        words = shlex.split(line, comments=True)
        if not words:
            continue
        comment = line[line.index("#"):] if "#" in line else ""
        exits = EXITS.search(comment)
        claimed = list(_claimed_files(words))
        written = WRITES.search(comment)
        if written:
            claimed += [w.strip() for w in re.split(r",| and ", written[1]) if w.strip()]
        text = re.sub(r"\s+", " ", line.split(" #")[0]).strip()
        out.append(Command(text, int(exits[1]) if exits else 0, tuple(claimed)))
    return out


def _claimed_files(words: list[str]) -> list[str]:
    for flag in ("-o", "--output", "--junit"):
        if flag in words[:-1]:
            yield words[words.index(flag) + 1]


def _python_claims(body: str) -> list[str]:
    return [w.strip() for line in body.splitlines() if (m := WRITES.search(line))
            for w in re.split(r",| and ", m[1]) if w.strip()]


def fresh_clone(where: Path) -> Path:
    """The repository's tracked files as they are now, with this checkout's virtual environment."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, (f.decode() for f in files)):
        source = ROOT / name
        if source.is_file() and not source.is_symlink():
            (where / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, where / name)
        elif source.is_symlink():
            (where / name).parent.mkdir(parents=True, exist_ok=True)
            os.symlink(os.readlink(source), where / name)
    (where / ".venv").symlink_to(Path(sys.prefix))
    return where


def _environment(clone: Path, cache: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith(("PYTEST", "SMARTBRAKE_", "VIRTUAL_ENV"))}
    env["SMARTBRAKE_CACHE"] = str(cache)  # one FMU cache for every page: built once, as on a user's machine
    env["PATH"] = os.pathsep.join([str(clone / ".venv" / "bin"), env.get("PATH", "")])
    env["HOME"] = str(clone / ".home")
    env["MPLBACKEND"] = "Agg"
    return env


def _check_claims(clone: Path, where: str, claims: tuple[str, ...] | list[str]) -> None:
    missing = [c for c in claims if not (clone / c).exists()]
    assert not missing, f"{where}: claims to write {missing}, which do not exist"


# ---------------------------------------------------------------------------- the structure
def test_every_document_has_examples_and_every_skip_says_why() -> None:
    assert (ROOT / "README.md") in DOCUMENTS
    found = [b for d in DOCUMENTS for b in blocks(d)]
    assert sum(b.lang == "sh" for b in found) >= 5
    for block in found:
        if "<!-- not run" in block.body:
            raise AssertionError(f"{block}: a not-run marker inside a block")
    for document in DOCUMENTS:
        text = document.read_text(encoding="utf-8")
        markers = re.findall(r"<!-- not run: ([^>]*?) -->\n[ ]*(.)", text)
        assert all(why.strip() and nxt == "`" for why, nxt in markers), f"{document}: a not-run marker must " \
            "give its reason and stand right above its block"


def test_the_parser_reads_exit_codes_and_claimed_files() -> None:
    block = Block(ROOT / "README.md", 1, "sh", ".venv/bin/smartbrake sweep a.toml -o out/s   # exits 1: by design\n"
                  "# a comment\nx --junit j.xml \\\n  -o out/r   # -> out/r/index.html, out/k\n", "")
    assert commands(block) == [
        Command(".venv/bin/smartbrake sweep a.toml -o out/s", 1, ("out/s",)),
        Command("x --junit j.xml -o out/r", 0, ("out/r", "j.xml", "out/r/index.html", "out/k")),
    ]


def test_the_readme_example_is_the_shipped_example_scenario() -> None:
    readmes = [d.read_text() for d in DOCUMENTS]
    blocks_toml = [b for text in readmes for b in re.findall(r"```toml\n(.*?)```", text, flags=re.S)]
    assert (ROOT / "scenarios" / "example.toml").read_text() in blocks_toml


def test_the_readme_quick_start_has_the_two_commands_ci_runs() -> None:
    readme = (ROOT / "README.md").read_text()
    quick = readme.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    commands_ = [line.split("#")[0].strip() for line in re.findall(r"```sh\n(.*?)```", quick, flags=re.S)[0].splitlines()]
    assert [c for c in commands_ if c] == ["make demo", "make test"]
    assert "make test" in (ROOT / ".ci" / "run").read_text()
    # first: the README's first section, and no command before it (they all need the set-up it does)
    assert re.findall(r"^## .*$", readme, flags=re.M)[0] == "## Quick start"
    assert readme.index("```sh") > readme.index("## Quick start")


# ---------------------------------------------------------------------------- running them
@pytest.fixture(scope="session")
def fmu_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("smartbrake-cache")


@pytest.mark.slow
@pytest.mark.parametrize("document", DOCUMENTS, ids=lambda d: str(d.relative_to(ROOT)))
def test_every_example_runs_as_written(document: Path, tmp_path: Path, fmu_build, fmu_cache_dir: Path) -> None:
    found = [b for b in blocks(document) if not b.not_run]
    if not found:
        pytest.skip(f"{document.name} has no example to run")
    clone = fresh_clone(tmp_path / "clone")
    # the set-up every page starts from: `make fmus` (a venv with the package, the FMUs in build/fmu)
    (clone / "build" / "fmu").mkdir(parents=True)
    for model in sorted(p.parent.name for p in (ROOT / "fmu_src").glob("*/variables.toml")):
        shutil.copy(fmu_build(model), clone / "build" / "fmu" / f"{model}.fmu")
    env = _environment(clone, fmu_cache_dir)
    for block in found:
        if block.lang == "python":
            script = tmp_path / f"block_{block.line}.py"
            script.write_text(block.body, encoding="utf-8")
            proc = subprocess.run([str(clone / ".venv" / "bin" / "python"), str(script)], cwd=clone, env=env,
                                  capture_output=True, text=True, timeout=900)
            assert proc.returncode == 0, f"{block}: python exited {proc.returncode}\n{proc.stdout}\n{proc.stderr}"
            _check_claims(clone, str(block), _python_claims(block.body))
            continue
        for command in commands(block):
            proc = subprocess.run(["bash", "-c", command.text], cwd=clone, env=env, capture_output=True, text=True,
                                  timeout=900, stdin=subprocess.DEVNULL)
            assert proc.returncode == command.exit_code, (
                f"{block}: `{command.text}` exited {proc.returncode}, the document says {command.exit_code}\n"
                f"{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
            _check_claims(clone, f"{block}: `{command.text}`", command.writes)


def test_every_relative_link_and_image_of_the_documents_exists() -> None:
    broken = []
    for document in DOCUMENTS:
        text = re.sub(r"```.*?```", "", document.read_text(encoding="utf-8"), flags=re.S)
        for target in re.findall(r"\]\(([^)\s]+)\)", text):
            path = target.split("#", 1)[0]
            if re.match(r"[a-z]+:", path) or not path:
                continue
            if not (document.parent / path).exists():
                broken.append(f"{document.relative_to(ROOT)}: {target}")
    assert broken == []
