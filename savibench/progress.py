"""Progress of long work, shown the same way by every long command.

On a terminal it is a live rich bar. Anywhere else (a log file, ``nohup``, a batch system, a pipe)
a live bar prints nothing until it ends, so the same display writes plain lines instead: one at a
task's first change, one at most every :data:`LOG_EVERY_SECONDS` while it runs, one when it finishes::

    [12:00:03] generating 1000 unheard episodes (cpu test, first use): 0/15
    [12:00:13] generating 1000 unheard episodes (cpu test, first use): 9/15 (10 s)
    [12:00:19] generating 1000 unheard episodes (cpu test, first use): 15/15, done (16 s)

Commands open a display with :func:`progress`. Work deep inside the library that a command does not
know about (episodes generated and scenes built on first use) reports through :func:`stage`, which
adds a row to the innermost open display and is silent when none is open, so the library stays quiet
when used from Python.

Example::

    with progress(console) as bar:
        task = bar.add_task("building cpu test scenes", total=15)
        for _ in range(15):
            bar.advance(task)
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    TaskID,
    TextColumn,
    TimeElapsedColumn,
)

LOG_EVERY_SECONDS = 10.0
"""Least time between two plain progress lines of one task."""

_open: list[Progress] = []  # the displays now open, innermost last
_FINISHED = float("inf")  # a task's entry in LoggedProgress._logged once its last line is out
_clock = time.monotonic


class LoggedProgress(Progress):
    """A rich progress display that, when its console is not a terminal, prints plain lines instead."""

    def __init__(self, *columns: ProgressColumn | str, console: Console | None = None, disable: bool = False):
        console = console or Console()
        self.plain = not disable and not console.is_terminal
        self._logged: dict[TaskID, float] = {}
        super().__init__(*columns, console=console, disable=disable or self.plain)

    def add_task(self, description: str, start: bool = True, total: float | None = 100.0, completed: int = 0,
                 visible: bool = True, **fields) -> TaskID:
        """Add a task (rich's signature). Fields the other tasks have default to "", so a library stage can
        join a command's display whose columns show the command's own fields."""
        known = {name: "" for task in self._tasks.values() for name in task.fields}
        return super().add_task(description, start, total, completed, visible, **{**known, **fields})

    def update(self, task_id: TaskID, **changes) -> None:
        """Change a task (rich's keywords); in plain mode a line follows if one is due (the first at once)."""
        super().update(task_id, **changes)
        self._log(task_id)

    def advance(self, task_id: TaskID, advance: float = 1) -> None:
        """Advance a task; in plain mode a line follows if one is due."""
        super().advance(task_id, advance)
        self._log(task_id)

    def finish(self, task_id: TaskID) -> None:
        """Mark a task's work as done; in plain mode its last line says so."""
        self._log(task_id, final=True)

    def _log(self, task_id: TaskID, force: bool = False, final: bool = False) -> None:
        if not self.plain or task_id not in self._tasks or self._logged.get(task_id) == _FINISHED:
            return
        task = self._tasks[task_id]
        now, first = _clock(), task_id not in self._logged
        final = final or (task.total is not None and task.completed >= task.total)
        if not (force or final or now - self._logged.get(task_id, -LOG_EVERY_SECONDS) >= LOG_EVERY_SECONDS):
            return
        self._logged[task_id] = _FINISHED if final else now
        self.console.print(_line(task.description, task.completed, task.total, task.fields,
                                 None if first and not final else task.elapsed, final),
                           markup=False, highlight=False, soft_wrap=True)


def _line(description: str, completed: float, total: float | None, fields: dict, elapsed: float | None,
          final: bool) -> str:
    """``[12:00:13] DESCRIPTION: 9/15, FIELD VALUE, done (10 s)``."""
    count = f": {completed:.0f}" + (f"/{total:.0f}" if total is not None else "") if total or completed else ""
    extra = "".join(f", {key} {value}" for key, value in fields.items() if value not in ("", "-", None))
    took = f" ({elapsed:.0f} s)" if elapsed is not None else ""
    return f"[{time.strftime('%H:%M:%S')}] {description}{count}{extra}{', done' if final else ''}{took}"


@contextlib.contextmanager
def progress(console: Console | None = None, *columns: ProgressColumn | str,
             disable: bool = False) -> Iterator[LoggedProgress]:
    """Open the progress display of a long command (default columns: description, bar, count, time)."""
    columns = columns or (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    display = LoggedProgress(*columns, console=console, disable=disable)
    with display:
        _open.append(display)
        try:
            yield display
        finally:
            _open.remove(display)


@contextlib.contextmanager
def stage(description: str, total: int | None = None) -> Iterator[Callable[..., None]]:
    """A row on the innermost open display for one piece of library work; yields ``advance(*ignored)``.

    The row goes away when the work ends (a plain log keeps its lines). Without an open display
    nothing is shown.
    """
    if not _open:
        yield lambda *ignored: None
        return
    display = _open[-1]
    task = display.add_task(description, total=total)
    display.update(task)  # its first line, in a log
    try:
        yield lambda *ignored: display.advance(task)
        display.finish(task)
    finally:
        display.remove_task(task)
