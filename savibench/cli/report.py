"""``savibench report``: REPORT.md and its figures from the committed leaderboards, beside the paper."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

console = Console()


def report_command(
        root: Path = typer.Option(Path("leaderboards"), "--root", help="Leaderboard folder (TASK.json, results/, "
                                  "runs/, findings.md); default: leaderboards/ in the current directory."),
        out: Path = typer.Option(None, "--out", help="Folder to write REPORT.md and figures/ into; default: --root."),
        check: bool = typer.Option(False, "--check", help="Write nothing; exit 1 if --root's REPORT.md is not what "
                                   "the report would write now."),
        no_replay: bool = typer.Option(False, "--no-replay", help="Trust the entries (replayed when submitted) "
                                       "instead of replaying their results files.")) -> None:
    """The paper's tables and figures from the committed leaderboards, with the paper's numbers beside ours."""
    from savibench.report import check_report, write_report

    if check:
        if check_report(root, replay=not no_replay):
            console.print(f"{Path(root) / 'REPORT.md'} is up to date")
            return
        console.print(f"{Path(root) / 'REPORT.md'} is stale: run `savibench report --root {root}` and commit it")
        raise typer.Exit(1)
    with console.status(f"reading {root}"):
        path = write_report(root, out, replay=not no_replay)
    console.print(f"wrote {path} and its figures")
