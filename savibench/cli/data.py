"""``savibench data``: offline datasets (labelled sounding steps) and supervised training on them."""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager

import typer
from rich.console import Console

app = typer.Typer(help="Offline datasets of labelled sounding steps, and supervised training of the goal "
                  "descriptor on them.", no_args_is_help=True)
console = Console()

TASK = typer.Option("unheard", "--task", help="Task whose clips the test split hears (heard: train third, "
                    "unheard: test third); train and val homes always hear their own split's third.")
HOMES = typer.Option(None, "--homes", help="Use only the first N homes of the split (quick runs).")


@contextmanager
def _progress(description: str):
    """A progress callback ``(done, total, advance, note)``: a bar on a terminal, else one plain line per call."""
    started = time.perf_counter()
    if console.is_terminal:
        from savibench.cli.scenes import progress

        with progress() as bar:
            task = bar.add_task(description, total=None)
            yield lambda done, total, advance, note: bar.update(task, completed=done, total=total,
                                                                 description=f"{description}: {note}")
        return

    def line(done: int, total: int, advance: int, note: str) -> None:
        print(f"{description}: {done}/{total} {note} ({time.perf_counter() - started:.0f} s)", flush=True)

    yield line


def _shard_reporter(report: Callable) -> Callable:
    def on_shard(done: int, total: int, pairs: int, skipped: bool) -> None:
        report(done, total, pairs, f"shard {done}/{total} ({pairs} pairs{', already built' if skipped else ''})")
    return on_shard


@app.command()
def audio(
    split: str = typer.Option(..., "--split", help="Scene split whose homes the pairs are drawn in: train, val "
                              "or test."),
    pairs: int = typer.Option(..., "--pairs", help="Number of (spectrogram, labels) pairs, spread evenly over "
                              "the homes."),
    seed: int = typer.Option(0, "--seed", help="Seeds every draw (object, receiver node, heading, window)."),
    task: str = TASK,
    preset: str = typer.Option("cpu", "--preset", help="Scene preset of the homes: cpu or paper."),
    homes: int = HOMES,
) -> None:
    """Build a dataset of labelled sounding steps in the cache (resumable: finished shards are kept)."""
    from savibench.data.audio_pairs import AudioPairsSpec, build_audio_pairs

    spec = AudioPairsSpec(split=split, pairs=pairs, seed=seed, task=task, preset=preset, homes=homes)
    started = time.perf_counter()
    with _progress(f"{split} audio pairs") as report:
        folder = build_audio_pairs(spec, on_shard=_shard_reporter(report))
    seconds = time.perf_counter() - started
    homes_text = f"{spec.home_count} home{'s' * (spec.home_count > 1)}"
    console.print(f"wrote {pairs:,} {split} pairs ({homes_text}, clips of the {spec.sound_split} third) to {folder} "
                  f"in {seconds:.0f} s", highlight=False)
