"""Sphinx directives that generate the references from the code, so that they cannot drift.

``smartbrake-cli``
    Every verb of ``smartbrake`` with its argparse help, as ``smartbrake VERB --help`` prints it.
``smartbrake-scenario-schema``
    Every table of a scenario file, from the pydantic models of ``smartbrake.scenarios.schema``:
    each key with its type, its default and its documentation (the ``#:`` comment above it).
"""

from __future__ import annotations

import contextlib
import inspect
import io
import re
import typing
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from pydantic import BaseModel
from sphinx.application import Sphinx
from sphinx.pycode import ModuleAnalyzer
from sphinx.util.docutils import SphinxDirective
from sphinx.util.nodes import nested_parse_with_titles


def _rst(directive: SphinxDirective, lines: list[str]) -> list[nodes.Node]:
    """Parse generated reStructuredText (with section titles) into the page."""
    container = nodes.section()
    container.document = directive.state.document
    nested_parse_with_titles(directive.state, StringList(lines, source="smartbrake_reference"), container)
    return list(container.children)


# ---------------------------------------------------------------------------- CLI
def verb_help(verb: str | None) -> str:
    """What ``smartbrake [VERB] --help`` prints."""
    from smartbrake.cli import main

    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        main([verb, "--help"] if verb else ["--help"])
    return out.getvalue().rstrip()


class CliReference(SphinxDirective):
    """``smartbrake --help`` and then every verb's help, one section each."""

    def run(self) -> list[nodes.Node]:
        from smartbrake.cli import VERBS

        lines = [".. code-block:: text", "", *("   " + line for line in verb_help(None).splitlines()), ""]
        for verb, entry in VERBS.items():
            title = f"smartbrake {verb}"
            lines += [title, "-" * len(title), "", str(entry[-1]).capitalize() + ".", "", ".. code-block:: text", ""]
            lines += ["   " + line for line in verb_help(verb).splitlines()]
            lines.append("")
        return _rst(self, lines)


# ---------------------------------------------------------------------------- scenario schema
def _models(root: type[BaseModel]) -> list[type[BaseModel]]:
    """``root`` and every model reachable from its fields, in the order first met."""
    seen: list[type[BaseModel]] = []

    def visit(tp: Any) -> None:
        if inspect.isclass(tp) and issubclass(tp, BaseModel):
            if tp not in seen:
                seen.append(tp)
                for field in tp.model_fields.values():
                    visit(field.annotation)
            return
        for arg in typing.get_args(tp):
            visit(arg)

    visit(root)
    return seen


def _dimension(tp: Any) -> Any:
    """The physical dimension a key's type carries (``si_unit``, ``example``), or None."""
    for meta in getattr(tp, "__metadata__", ()):
        if hasattr(meta, "si_unit"):
            return meta
    for arg in typing.get_args(tp):
        found = _dimension(arg)
        if found is not None:
            return found
    return None


def _kind(model: type[BaseModel], name: str) -> tuple[str, str]:
    """The key's type for the table and, for a physical quantity, how to write it."""
    field = model.model_fields[name]
    dimension = _dimension(field.annotation)
    for klass in model.__mro__:
        raw = getattr(klass, "__annotations__", {}).get(name)
        if isinstance(raw, str) and raw != "Optional":  # the generated parameter tables annotate "Optional"
            shown = raw
            break
    else:
        shown = (f"{dimension.name} | None" if type(None) in typing.get_args(field.annotation) else dimension.name) \
            if dimension is not None else re.sub(r"\b(typing|pathlib|builtins)\.", "", str(field.annotation))
    if dimension is None:
        return shown, ""
    return (f"{shown} [{dimension.si_unit}]",
            f"A bare number is in {dimension.si_unit}; or a string with a unit, e.g. ``{dimension.example!r}``.")


def _default(field: Any) -> str:
    if field.is_required():
        return "required"
    if field.default_factory is not None:
        return "(table)" if inspect.isclass(field.default_factory) else "see below"
    value = field.default
    return "none" if value is None else f"``{value!r}``"


def _attribute_docs(model: type[BaseModel]) -> dict[str, str]:
    docs: dict[str, str] = {}
    for klass in reversed(model.__mro__):
        if not issubclass(klass, BaseModel) or klass is BaseModel:
            continue
        try:
            found = ModuleAnalyzer.for_module(klass.__module__).find_attr_docs()
        except Exception:
            continue
        for (scope, attr), lines in found.items():
            if scope == klass.__qualname__:
                docs[attr] = " ".join(line.strip() for line in lines if line.strip())
    return docs


def _cell(text: str) -> str:
    return text.replace("\n", " ") or " "


class ScenarioSchema(SphinxDirective):
    """One section per table of a scenario file, with a row per key."""

    def run(self) -> list[nodes.Node]:
        from smartbrake.scenarios.schema import Scenario

        lines: list[str] = []
        for model in _models(Scenario):
            lines += [f".. rubric:: {model.__name__}", ""]
            doc = inspect.getdoc(model) or ""
            if doc and model.__doc__ is not BaseModel.__doc__:
                lines += [*doc.splitlines(), ""]
            docs = _attribute_docs(model)
            rows = []
            for name, field in model.model_fields.items():
                kind, how = _kind(model, name)
                meaning = " ".join(part for part in (docs.get(name, ""), how) if part)
                rows.append((name, kind, _default(field), meaning))
            if rows:
                lines += [".. list-table::", "   :header-rows: 1", "   :widths: 18 22 14 46", "",
                          "   * - key", "     - type", "     - default", "     - meaning"]
                for name, kind, default, text in rows:
                    lines += [f"   * - ``{name}``", f"     - ``{_cell(kind)}``", f"     - {_cell(default)}",
                              f"     - {_cell(text)}"]
                lines.append("")
        return _rst(self, lines)


def setup(app: Sphinx) -> dict[str, Any]:
    app.add_directive("smartbrake-cli", CliReference)
    app.add_directive("smartbrake-scenario-schema", ScenarioSchema)
    return {"version": "1", "parallel_read_safe": True}
