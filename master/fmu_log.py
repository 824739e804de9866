"""What an FMU logged at Warning or worse during a run, once per message, for people.

An FMU's logger can say the same thing every step; a run shows each message once, with how
often it came and the simulated time it first came at. The smartbrake FMUs begin every
message with their model time (``fmu_src/fmi/fmu_model.h``'s ``TIME_PREFIX``: in a step, the
step's communication point), also inside the C step loop, which steps without Python; for
another FMU the time is the master's, where it knows it (the Python step loop, an event).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from smartbrake.errors import fmi_status_name

#: The lowest status kept: fmi2Warning (OK messages are the FMU's debug logging).
WARNING = 1
#: Distinct messages kept per slot and run; further ones are only counted.
LIMIT = 20
#: The model time a smartbrake FMU's message begins with (``TIME_PREFIX``, ``"t = %.9g s: "``).
_TIME_PREFIX = re.compile(r"t = ([-+0-9.eE]+) s: ")


def split_time(message: str) -> tuple[float | None, str]:
    """The model time [s] that ``message`` begins with (None: none) and the text after it."""
    match = _TIME_PREFIX.match(message)
    if match is None:
        return None, message
    try:
        return float(match.group(1)), message[match.end():]
    except ValueError:
        return None, message


@dataclass
class Notice:
    """One distinct message: its FMI status, text, first simulated time [s] (None: unknown) and count."""

    status: str
    text: str
    time: float | None
    count: int = 1

    def line(self, slot: str) -> str:
        """``controller: Warning at t = 0.1 s: ... (3 times)``."""
        at = f" at t = {self.time:.6g} s" if self.time is not None else ""
        times = f" ({self.count} times)" if self.count > 1 else ""
        return f"{slot}: {self.status}{at}: {self.text}{times}"


class Notices:
    """The messages of one slot's run, by (status, text), in the order they first came."""

    def __init__(self) -> None:
        self._by_key: dict[tuple[int, str], Notice] = {}
        self.dropped = 0

    def clear(self) -> None:
        self._by_key.clear()
        self.dropped = 0

    def add(self, status: int, message: str, now_ns: int | None) -> None:
        """Keep a message of ``status`` >= Warning, at the model time it begins with (:func:`split_time`),
        else at the master's simulated time ``now_ns`` (None: unknown)."""
        if status < WARNING:
            return
        at, text = split_time(message)
        notice = self._by_key.get((status, text))
        if notice is not None:
            notice.count += 1
        elif len(self._by_key) < LIMIT:
            self._by_key[(status, text)] = Notice(fmi_status_name(status), text,
                                                  at if at is not None or now_ns is None else now_ns * 1e-9)
        else:
            self.dropped += 1

    def lines(self, slot: str) -> list[str]:
        """One line per distinct message, and one for those beyond :data:`LIMIT`."""
        out = [notice.line(slot) for notice in self._by_key.values()]
        if self.dropped:
            out.append(f"{slot}: {self.dropped} more messages at Warning or worse, not shown")
        return out
