"""Mode 2's method and its record stay two halves of one text (controller.cancellation's docstring,
``docs/mode2-record.md``): the record has one section per numbered point of the docstring, with the
point's title, and every reference to an entry of the record, from the docstring (``record N, *Title*``)
or from anywhere in the repository (``docs/mode2-record.md, N, *Title*``), names an entry that the
record has under that point. Truth: the two files as written (no rendering), and the repository's
tracked files as git lists them."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

from smartbrake.controller import cancellation

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "mode2-record.md"
# the docstring's points: "N. **Title.** ..." or "N. **Title** (...)" at the start of a line
POINT = re.compile(r"^(\d+)\. \*\*([^*]+?)\.?\*\*", re.M)
DOC_REF = re.compile(r"\brecord (\d+), \*([^*]+)\*")
REPO_REF = re.compile(r"docs/mode2-record\.md, (\d+), \*([^*]+)\*")


def _record_entries() -> dict[int, list[str]]:
    """The record's points and the titles of their entries ("## N. Title", then "### Title"s)."""
    entries: dict[int, list[str]] = {}
    point = 0
    for line in RECORD.read_text(encoding="utf-8").splitlines():
        if m := re.match(r"## (\d+)\. (.+)$", line):
            point = int(m[1])
            entries[point] = []
        elif line.startswith("### "):
            assert point, f"an entry before the first point: {line}"
            entries[point].append(line[4:].strip())
    return entries


def _flat(text: str) -> str:
    """A reference wrapped over lines (of a comment or a docstring) as one line."""
    return re.sub(r"\s*\n\s*(?:#\s*|\*\s+)?", " ", text)


def _named(entries: dict[int, list[str]], point: int, title: str) -> bool:
    title = " ".join(title.split()).lower()
    return any(e.lower().startswith(title) for e in entries.get(point, []))


def test_the_record_has_a_section_per_point_of_the_method() -> None:
    doc = cancellation.__doc__
    assert doc is not None
    points = [(int(n), t.strip()) for n, t in POINT.findall(doc)]
    assert [n for n, _ in points] == list(range(1, len(points) + 1)) and len(points) >= 10
    headings = re.findall(r"^## (\d+)\. (.+)$", RECORD.read_text(encoding="utf-8"), flags=re.M)
    assert [(int(n), t.strip()) for n, t in headings] == points
    assert "docs/mode2-record.md" in doc  # the method points to its record


def _titles_by_point(doc: str) -> list[tuple[int, str]]:
    """The titles in italics (two words or more) in each numbered point of the docstring: the names of
    the rules, each an entry of the record under the same point."""
    starts = [(m.start(), int(m[1])) for m in POINT.finditer(doc)]
    out = []
    for (at, n), (end, _) in zip(starts, [*starts[1:], (len(doc), 0)]):
        text = re.sub(r"\*\*[^*]+\*\*", "", re.sub(r"``.*?``", "", _flat(doc[at:end])))
        out += [(n, t) for t in re.findall(r"\*([^*\s][^*]*?)\*", text) if len(t.split()) > 1]
    return out


def test_every_reference_into_the_record_names_an_entry_of_it() -> None:
    entries = _record_entries()
    doc = cancellation.__doc__ or ""
    doc_refs = [(int(n), t) for n, t in DOC_REF.findall(_flat(doc))] + _titles_by_point(doc)
    assert len(doc_refs) >= 20
    missing = [f"docstring: record {n}, *{t}*" for n, t in doc_refs if not _named(entries, n, t)]
    files = subprocess.run(["git", "ls-files", "-z", "*.py", "*.md", "*.c", "*.h", "*.toml"], cwd=ROOT,
                           capture_output=True, check=True).stdout.decode().split("\0")
    repo_refs = 0
    for name in filter(None, files):
        path = ROOT / name
        if not path.is_file():
            continue
        for n, t in REPO_REF.findall(_flat(path.read_text(encoding="utf-8", errors="replace"))):
            repo_refs += 1
            if not _named(entries, int(n), t):
                missing.append(f"{name}: docs/mode2-record.md, {n}, *{t}*")
    assert repo_refs >= 5
    assert missing == []


def test_the_method_stays_short_and_the_record_holds_the_figures() -> None:
    # the method is read first, by every helper and user: about 20 KB (it was 97 KB with the record in it);
    # a finding goes to the record's page, under its point
    doc = cancellation.__doc__ or ""
    assert len(doc.encode()) < 24_000
    record = RECORD.read_text(encoding="utf-8")
    assert len(record.encode()) > 3 * len(doc.encode())
