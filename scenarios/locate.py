"""Find the line of a key in a TOML text, for error messages (tomllib gives no positions).

:class:`KeyLocator` scans a TOML document that :mod:`tomllib` has already accepted
and records, for every key path, the line where it is defined: table headers
(``[inputs.p_ref]``), array-of-table entries (``[[checks]]`` as ``checks[0]``, ...),
keys (dotted or not), inline-table keys, and the elements of (nested, multi-line)
arrays (``steps[2]``). A path that is not in the text (a missing key, an index past
the end) maps to the line of its nearest recorded ancestor.
"""

from __future__ import annotations

import bisect
import re

from .profiles import KeyPath

__all__ = ["KeyLocator", "format_key_path"]

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def format_key_path(path: KeyPath) -> str:
    """Write a key path the way a user reads it: ``inputs.p_ref.steps[2][1]``.

    Parameters
    ----------
    path : tuple of str and int
        Keys and list indices from the document root.

    Returns
    -------
    str
        Dotted keys (quoted where not bare), list indices in brackets; ``""`` for
        the root.
    """
    text = ""
    for part in path:
        if isinstance(part, int):
            text += f"[{part}]"
        else:
            key = part if _BARE_KEY.fullmatch(part) else '"' + part.replace('"', '\\"') + '"'
            text += ("." if text else "") + key
    return text


class KeyLocator:
    """Map key paths of one TOML document to 1-based line numbers.

    Parameters
    ----------
    text : str
        The TOML document. It should be valid TOML; on anything unexpected the scan
        stops and keeps what it found so far.
    """

    def __init__(self, text: str) -> None:
        self._text = text
        self._line_starts = [0] + [match.end() for match in re.finditer("\n", text)]
        self._lines: dict[KeyPath, int] = {}
        self._array_index: dict[KeyPath, int] = {}
        self._pos = 0
        try:
            self._scan()
        except (IndexError, ValueError):
            pass

    def line_of(self, path: KeyPath) -> int:
        """Return the line of ``path``, or of its nearest recorded ancestor (1 for none).

        Parameters
        ----------
        path : tuple of str and int
            Keys and list indices from the document root.

        Returns
        -------
        int
            1-based line number.
        """
        for length in range(len(path), 0, -1):
            line = self._lines.get(tuple(path[:length]))
            if line is not None:
                return line
        return 1

    def has(self, path: KeyPath) -> bool:
        """Whether ``path`` itself is written in the document."""
        return tuple(path) in self._lines

    # -- scanning ---------------------------------------------------------------------

    def _line(self, pos: int) -> int:
        return bisect.bisect_right(self._line_starts, pos)

    def _record(self, path: KeyPath, pos: int, *, overwrite: bool = True) -> None:
        if overwrite:
            self._lines[path] = self._line(pos)
        else:
            self._lines.setdefault(path, self._line(pos))

    def _peek(self, count: int = 1) -> str:
        return self._text[self._pos : self._pos + count]

    def _skip_blank(self, *, newlines: bool) -> None:
        text = self._text
        while self._pos < len(text):
            char = text[self._pos]
            if char in " \t\r" or (newlines and char == "\n"):
                self._pos += 1
            elif char == "#":
                end = text.find("\n", self._pos)
                self._pos = len(text) if end < 0 else end
            else:
                return

    def _scan(self) -> None:
        table: KeyPath = ()
        while True:
            self._skip_blank(newlines=True)
            if self._pos >= len(self._text):
                return
            start = self._pos
            if self._peek(2) == "[[":
                self._pos += 2
                keys = self._read_key()
                self._expect("]]")
                table = self._concrete(keys, start, new_entry=True)
            elif self._peek() == "[":
                self._pos += 1
                keys = self._read_key()
                self._expect("]")
                table = self._concrete(keys, start, new_entry=False)
            else:
                self._read_pair(table)

    def _concrete(self, keys: tuple[str, ...], pos: int, *, new_entry: bool) -> KeyPath:
        """Turn a header's keys into a concrete path, inserting array-of-table indices."""
        path: KeyPath = ()
        for depth, key in enumerate(keys):
            path = (*path, key)
            last = depth == len(keys) - 1
            if last and new_entry:
                index = self._array_index.get(path, -1) + 1
                self._array_index[path] = index
                self._record(path, pos, overwrite=False)
                path = (*path, index)
            elif path in self._array_index:
                path = (*path, self._array_index[path])
            self._record(path, pos, overwrite=last)
        return path

    def _expect(self, token: str) -> None:
        self._skip_blank(newlines=False)
        if self._peek(len(token)) != token:
            raise ValueError(f"expected {token!r}")
        self._pos += len(token)

    def _read_key(self) -> tuple[str, ...]:
        keys: list[str] = []
        while True:
            self._skip_blank(newlines=False)
            char = self._peek()
            if char in "\"'":
                keys.append(self._read_string())
            else:
                match = _BARE_KEY.match(self._text, self._pos)
                if match is None:
                    raise ValueError("expected a key")
                keys.append(match.group())
                self._pos = match.end()
            self._skip_blank(newlines=False)
            if self._peek() != ".":
                return tuple(keys)
            self._pos += 1

    def _read_pair(self, table: KeyPath) -> None:
        start = self._pos
        keys = self._read_key()
        path = table
        for key in keys[:-1]:
            path = (*path, key)
            self._record(path, start, overwrite=False)
        path = (*path, keys[-1])
        self._record(path, start)
        self._expect("=")
        self._skip_blank(newlines=False)
        self._read_value(path)

    def _read_value(self, path: KeyPath) -> None:
        char = self._peek()
        if char in "\"'":
            self._read_string()
        elif char == "[":
            self._read_array(path)
        elif char == "{":
            self._read_inline_table(path)
        else:
            text = self._text
            while self._pos < len(text) and text[self._pos] not in ",]}\n#":
                self._pos += 1

    def _read_array(self, path: KeyPath) -> None:
        self._pos += 1
        index = 0
        while True:
            self._skip_blank(newlines=True)
            if self._peek() == "]":
                self._pos += 1
                return
            self._record((*path, index), self._pos)
            self._read_value((*path, index))
            self._skip_blank(newlines=True)
            if self._peek() == ",":
                self._pos += 1
            index += 1

    def _read_inline_table(self, path: KeyPath) -> None:
        self._pos += 1
        while True:
            self._skip_blank(newlines=True)
            if self._peek() == "}":
                self._pos += 1
                return
            self._read_pair(path)
            self._skip_blank(newlines=True)
            if self._peek() == ",":
                self._pos += 1

    def _read_string(self) -> str:
        text = self._text
        quote = text[self._pos]
        if text.startswith(quote * 3, self._pos):
            end = text.find(quote * 3, self._pos + 3)
            if quote == '"':
                end = self._pos + 3
                while not text.startswith('"""', end):
                    end += 2 if text[end] == "\\" else 1
            if end < 0:
                raise ValueError("unterminated string")
            while text.startswith(quote, end + 3):  # up to two quotes may end the content
                end += 1
            value = text[self._pos + 3 : end]
            self._pos = end + 3
            return value
        pos = self._pos + 1
        while text[pos] != quote:
            pos += 2 if (quote == '"' and text[pos] == "\\") else 1
        value = text[self._pos + 1 : pos]
        self._pos = pos + 1
        return value
