"""``savibench leaderboard``: submit a results file (validated and replayed), show a board, compare entries."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from savibench.metrics import METRICS

app = typer.Typer(help="Submit results files, show leaderboards, compare entries by paired differences.",
                  no_args_is_help=True)
console = Console()

ROOT = typer.Option(Path("leaderboards"), "--root", help="Leaderboard folder (TASK.json, TASK.md, results/); "
                    "default: leaderboards/ in the current directory, as in a checkout.")
TASK = typer.Option("unheard", "--task", help="Task name (see `savibench tasks list`).")


@app.command()
def submit(results: Path = typer.Argument(..., help="Results file written by `savibench eval`."),
           root: Path = ROOT,
           no_verify: bool = typer.Option(False, "--no-verify", help="Replay only; do not re-run the agent.")) -> None:
    """Validate and replay a results file (re-run the agent where possible) and add it to its leaderboard."""
    from savibench import leaderboard as boards

    with console.status(f"replaying {results}"):
        entry = boards.submit(results, root, verify=not no_verify)
    console.print(f"accepted {boards.entry_label(entry)} {entry['agent_version']} as [bold]{entry['status']}[/] "
                  f"({entry['status_detail']}); leaderboard: {Path(root) / entry['task']}.md", highlight=False)


@app.command()
def show(task: str = TASK, root: Path = ROOT) -> None:
    """Print a task's leaderboard, ranked by Success, with 95% intervals."""
    from savibench import leaderboard as boards

    console.print(boards.show(task, root))


@app.command()
def compare(a: str = typer.Argument(..., help="Entry A: agent name, AGENT+perfect-stopping, or a results .json."),
            b: str = typer.Argument(..., help="Entry B."),
            task: str = TASK, root: Path = ROOT) -> None:
    """Paired differences A − B on the episodes both ran, with scene-clustered 95% intervals."""
    from savibench import leaderboard as boards

    rows = [(metric, boards.compare(task, a, b, root, metric)) for metric in METRICS]
    shared = rows[0][1]
    table = Table("metric", "A − B", "95% CI", "excludes 0",
                  title=f"{a} − {b} on {task}: {shared.n_episodes} shared episodes in {shared.n_scenes} scenes")
    for metric, diff in rows:
        scale, unit = (1.0, " m") if metric == "dtg" else (100.0, " pts")
        table.add_row(boards.METRIC_LABELS[metric], f"{diff.mean * scale:+.1f}{unit}",
                      f"[{diff.ci_low * scale:+.1f}, {diff.ci_high * scale:+.1f}]",
                      "yes" if diff.excludes_zero else "no")
    console.print(table)
