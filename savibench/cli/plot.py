"""``savibench plot``: figures from results files and training runs."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

from savibench.cli.train import plot_training_command

app = typer.Typer(help="Figures: success vs silence and an episode's trajectory (results files); learning curves "
                  "(run directories).", no_args_is_help=True)
console = Console()


@app.command()
def silence(results: list[Path] = typer.Option(..., "--results", help="Results file; repeat for several agents."),
            out: Path = typer.Option(..., "--out", help="PNG to write.")) -> None:
    """Cumulative success vs silence ratio (the paper's Fig. 5), one curve per results file."""
    from savibench.plots import plot_silence

    console.print(f"wrote {plot_silence(results, out)}")


@app.command()
def trajectory(results: Path = typer.Option(..., "--results", help="Results file."),
               episode: str = typer.Option(..., "--episode", help="Episode id, e.g. cpu-test-00-00003."),
               out: Path = typer.Option(..., "--out", help="PNG to write.")) -> None:
    """Top-down map of one episode's replayed path, start, goal, view points and where the sound stopped."""
    from savibench.plots import plot_trajectory

    console.print(f"wrote {plot_trajectory(results, episode, out)}")


app.command("training")(plot_training_command)
