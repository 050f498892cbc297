"""User-facing errors.

Every error a user can hit is a :class:`SavibenchError` whose message is one line naming the
input, what is wrong with it and what to do. The CLI prints it without a traceback and exits 2.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class SavibenchError(Exception):
    """An error caused by user input, printed by the CLI as one line."""


def unknown(kind: str, value: object, allowed: Iterable[object]) -> SavibenchError:
    """Build the error for an unknown name, with a "did you mean" hint and the allowed values."""
    allowed = [str(a) for a in allowed]
    close = difflib.get_close_matches(str(value), allowed, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    shown = ", ".join(allowed) if len(allowed) <= 25 else ", ".join(allowed[:25]) + ", ..."
    return SavibenchError(f"unknown {kind} {value!r}.{hint} Allowed: {shown}.")


def check_at_least(option: str, value: int | None, minimum: int, hint: str = "") -> None:
    """Refuse a command-line number below ``minimum`` (None, an option left out, passes), naming the
    option and the value; ``hint`` says what to give instead."""
    if value is not None and value < minimum:
        raise SavibenchError(f"{option} {value} must be at least {minimum}{'; ' + hint if hint else ''}.")
