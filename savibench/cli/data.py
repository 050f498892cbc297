"""``savibench data``: offline datasets (labelled sounding steps) and supervised training on them."""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import contextmanager
from pathlib import Path

import typer
from rich.console import Console

app = typer.Typer(help="Offline datasets of labelled sounding steps, and supervised training of the goal "
                  "descriptor on them.", no_args_is_help=True)
console = Console()

TASK = typer.Option(None, "--task", help="Task whose clips the test split hears (heard: train third, "
                    "unheard: test third) and whose distractor sounds it hears; train and val homes always hear "
                    "their own split's third and distractors. Default: unheard, or distractor with distractors.")
PLAIN_EVERY_SECONDS = 10.0
HOMES = typer.Option(None, "--homes", help="Use only the first N homes of the split (quick runs).")


@contextmanager
def _progress(description: str):
    """A progress callback ``(done, total, note)``: a bar on a terminal, else a plain line at the end of
    each unit of work and at most every :data:`PLAIN_EVERY_SECONDS` within one."""
    started = time.perf_counter()
    if console.is_terminal:
        from savibench.cli.scenes import progress

        with progress() as bar:
            task = bar.add_task(description, total=None)
            yield lambda done, total, note: bar.update(task, completed=done, total=total,
                                                                 description=f"{description}: {note}")
        return

    printed = [-PLAIN_EVERY_SECONDS]

    def line(done: int, total: int, note: str) -> None:
        now = time.perf_counter() - started
        if done == total or now - printed[0] >= PLAIN_EVERY_SECONDS:
            printed[0] = now
            print(f"{description}: {done}/{total} {note} ({now:.0f} s)", flush=True)

    yield line


def _shard_reporter(report: Callable) -> Callable:
    def on_shard(done: int, total: int, pairs: int, skipped: bool) -> None:
        report(done, total, f"shard {done}/{total} ({pairs} pairs{', already built' if skipped else ''})")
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
    distractor: bool = typer.Option(False, "--distractor", help="Every pair also hears a distractor sound elsewhere "
                                    "in the home, as in the distractor task (data for location-with-category)."),
) -> None:
    """Build a dataset of labelled sounding steps in the cache (resumable: finished shards are kept)."""
    from savibench.data.audio_pairs import AudioPairsSpec, build_audio_pairs

    spec = AudioPairsSpec(split=split, pairs=pairs, seed=seed, task=_task(task, distractor), preset=preset,
                          homes=homes, distractor=distractor)
    started = time.perf_counter()
    with _progress(f"{split} audio pairs") as report:
        folder = build_audio_pairs(spec, on_shard=_shard_reporter(report))
    seconds = time.perf_counter() - started
    homes_text = f"{spec.home_count} home{'s' * (spec.home_count > 1)}"
    heard = f", {spec.distractor_split} distractors" if distractor else ""
    console.print(f"wrote {pairs:,} {split} pairs ({homes_text}, clips of the {spec.sound_split} third{heard}) to "
                  f"{folder} in {seconds:.0f} s", highlight=False)


def _task(task: str | None, distractor: bool) -> str:
    """The --task given, else the task whose data these are: distractor with distractors, else unheard."""
    return task or ("distractor" if distractor else "unheard")


@app.command()
def train(
    module: str = typer.Option(..., "--module", help="What to train: location (f_D^L, MSE in metres), category "
                               "(f_D^C, cross-entropy) or location-with-category (f_D^L reading the one-hot "
                               "target category too, for the distractor task)."),
    out: Path = typer.Option(..., "--out", help="Run directory: run.json, metrics.jsonl, checkpoint.pt, best.pt."),
    pairs: int = typer.Option(20_000, "--pairs", help="Train-split pairs (the dataset is built first if missing)."),
    val_pairs: int = typer.Option(2_000, "--val-pairs", help="Val-split pairs scored after every epoch."),
    data_seed: int = typer.Option(0, "--data-seed", help="Seed of both datasets."),
    epochs: int = typer.Option(5, "--epochs", help="Passes over the train pairs (with --resume: the new total)."),
    batch_size: int = typer.Option(256, "--batch-size", help="Pairs per Adam step."),
    lr: float = typer.Option(1e-3, "--lr", help="Adam learning rate."),
    seed: int = typer.Option(0, "--seed", help="Seeds the initialisation and the minibatch order."),
    preset: str = typer.Option("cpu", "--preset", help="Training preset: cpu (lean widths) or paper (the official "
                               "widths). The homes are the task's preset's."),
    task: str = TASK,
    homes: int = HOMES,
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its checkpoint.pt."),
    threads: int = typer.Option(None, "--threads", help="Torch threads (default: torch's, one per core); on a "
                                "machine busy with other work 1 can be many times faster."),
) -> None:
    """Train a goal descriptor network on `data audio` pairs of the train split, scored on the val split;
    keeps the best checkpoint by val loss."""
    import torch

    from savibench.data.audio_pairs import AudioPairsSpec, build_audio_pairs, load_audio_pairs
    from savibench.errors import SavibenchError
    from savibench.tasks import load_task
    from savibench.train.descriptor import descriptor_widths
    from savibench.train.supervised import SupervisedConfig, objective_named, train_supervised

    objective = objective_named(module)
    if threads is not None:
        if threads < 1:
            raise SavibenchError(f"--threads {threads} must be at least 1.")
        torch.set_num_threads(threads)
    config = SupervisedConfig(epochs=epochs, batch_size=batch_size, lr=lr, seed=seed, preset=preset)
    config.check()
    descriptor_widths(preset)
    task = _task(task, objective.distractor_data)
    scene_preset = load_task(task).preset
    datasets = {}
    for split, count in (("train", pairs), ("val", val_pairs)):
        spec = AudioPairsSpec(split=split, pairs=count, seed=data_seed, task=task, preset=scene_preset, homes=homes,
                              distractor=objective.distractor_data)
        with _progress(f"{split} audio pairs") as report:
            build_audio_pairs(spec, on_shard=_shard_reporter(report))
        datasets[split] = load_audio_pairs(spec)
    with _progress(f"{objective.name} ({preset})") as report:
        def on_epoch(record: dict) -> None:
            scores = ", ".join(f"{key} {value:.4g}" for key, value in record.items() if key.startswith("val_"))
            console.print(f"epoch {record['epoch']}: {scores} ({record['seconds']:.0f} s)", highlight=False)

        records = train_supervised(objective, datasets["train"], datasets["val"], out, config, resume=resume,
                                   on_batch=lambda epoch, done, total: report(done, total, f"epoch {epoch}"),
                                   on_epoch=on_epoch)
    if not records:
        console.print(f"{out} is already trained to {epochs} epochs; raise --epochs to continue it.")
        return
    console.print(f"wrote {out / 'checkpoint.pt'}, {out / 'best.pt'} (epoch {records[-1]['best_epoch']}), "
                  f"{out / 'metrics.jsonl'}", highlight=False)
