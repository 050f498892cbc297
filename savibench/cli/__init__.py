"""The ``savibench`` command line (typer). Every user error prints one line and exits 2."""

from __future__ import annotations

import sys
import warnings

import typer
from rich.console import Console

from savibench import __version__
from savibench.cli import bench, catalog, data, leaderboard, plot, scenes, sounds
from savibench.cli.evaluate import eval_command
from savibench.cli.report import report_command
from savibench.cli.reproduce import reproduce_command
from savibench.cli.train import train_command
from savibench.errors import SavibenchError

app = typer.Typer(
    name="savibench",
    help="Semantic audio-visual navigation benchmark: scenes, sounds, tasks, agents, evaluation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    add_completion=False,
)
app.add_typer(scenes.app, name="scenes")
app.add_typer(sounds.app, name="sounds")
app.add_typer(catalog.episodes_app, name="episodes")
app.add_typer(catalog.tasks_app, name="tasks")
app.add_typer(catalog.agents_app, name="agents")
app.add_typer(data.app, name="data")
app.command("eval")(eval_command)
app.command("train")(train_command)
app.add_typer(leaderboard.app, name="leaderboard")
app.add_typer(plot.app, name="plot")
app.command("report")(report_command)
app.add_typer(bench.app, name="bench")
app.command("reproduce")(reproduce_command)

err = Console(stderr=True)


def _version(value: bool) -> None:
    if value:
        print(f"savibench {__version__}")
        raise typer.Exit()


@app.callback()
def _root(version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")) -> None:
    """Semantic audio-visual navigation benchmark."""


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> str:
    return f"warning: {message}\n"


def main() -> None:
    """Entry point of the ``savibench`` script."""
    warnings.formatwarning = _one_line_warning
    try:
        app()
    except SavibenchError as exc:
        err.print(f"[bold red]error:[/] {exc}", highlight=False, soft_wrap=True)
        sys.exit(2)
    except KeyboardInterrupt:
        _interrupted()
    except SystemExit as exc:
        if exc.code == 130:  # typer turns Ctrl-C inside a command into a silent Exit(130)
            _interrupted()
        raise


def _interrupted() -> None:
    err.print("interrupted; finished work is kept (caches and partial results resume)")
    sys.exit(130)
