"""``savibench sounds``: build, list and export the sound bank (object sounds and distractors); listen at a pose."""

from __future__ import annotations

import re
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from savibench.errors import SavibenchError
from savibench.sim.semantics import CATEGORIES
from savibench.sim.sounds import (
    SPLITS,
    build_sound_bank,
    load_sound_bank,
    synthetic_bank_dir,
    write_wav,
)

app = typer.Typer(help="Build, list and export the sound bank (object sounds and distractors); listen at a pose.",
                  no_args_is_help=True)
console = Console()

SOUND_BANK = typer.Option(None, "--sound-bank", help="Your own sound bank (SoundSpaces layout); default: synthetic.")
SEED = typer.Option(0, "--seed", help="Seed of the synthetic bank (also gives a user bank its distractors).")


def distractor_kind(name: str) -> str:
    """The family of a distractor name: ``phone_ring_2`` -> ``phone_ring``."""
    return re.sub(r"_\d+$", "", name)


@app.command()
def build(seed: int = SEED, sound_bank: str = SOUND_BANK) -> None:
    """Synthesise the default bank and cache it (with --sound-bank: check your own bank instead)."""
    from savibench.cli.scenes import progress

    if sound_bank:
        bank = load_sound_bank(sound_bank, seed)
        console.print(f"sound bank {bank.source} is valid (hash {bank.content_hash})")
        return
    with progress() as bar:
        task = bar.add_task(f"synthesising sounds, seed {seed}", total=None)
        bank = build_sound_bank(seed, progress=lambda name, done, total: bar.update(
            task, completed=done, total=total, description=f"synthesised {name}"))
    console.print(f"wrote {bank.source} to {synthetic_bank_dir(seed)} (hash {bank.content_hash})")


@app.command("list")
def list_sounds(split: str = typer.Option(None, "--split", help="Only this split: train, val or test."),
                seed: int = SEED, sound_bank: str = SOUND_BANK) -> None:
    """List the clips and distractors: name, kind (category or distractor family), split, seconds."""
    bank = load_sound_bank(sound_bank, seed)
    splits = SPLITS if split is None else (split,)
    table = Table("name", "kind", "split", "seconds", title=f"sound bank {bank.source} (hash {bank.content_hash})")
    for part in splits:
        for category in CATEGORIES:
            table.add_row(category, "category", part, f"{bank.clip(category, part).size / bank.sample_rate:.1f}")
    for part in splits:
        for name in bank.distractor_names(part):
            seconds = bank.distractor(name).size / bank.sample_rate
            table.add_row(name, f"distractor: {distractor_kind(name)}", part, f"{seconds:.1f}")
    console.print(table)


@app.command()
def export(out: Path = typer.Option(..., "--out", help="The WAV file to write."),
           category: str = typer.Option(None, "--category", help="A category's clip (needs --split)."),
           split: str = typer.Option(None, "--split", help="Which third of the category's clip: train, val, test."),
           distractor: str = typer.Option(None, "--distractor", help="A distractor sound instead, by name."),
           seed: int = SEED, sound_bank: str = SOUND_BANK) -> None:
    """Write one clip or distractor of the bank to a 16 kHz, 16-bit WAV file."""
    if (category is None) == (distractor is None):
        raise SavibenchError("export needs either --category NAME --split SPLIT or --distractor NAME.")
    if category is not None and split is None:
        raise SavibenchError(f"--category {category} needs --split (train, val or test).")
    if out.suffix.lower() != ".wav":
        raise SavibenchError(f"--out {out} must be a .wav file.")
    bank = load_sound_bank(sound_bank, seed)
    wave = bank.clip(category, split) if category is not None else bank.distractor(distractor)
    try:
        write_wav(out, wave)
    except OSError as exc:
        raise SavibenchError(f"cannot write {out} ({exc.strerror or exc}); choose a writable path.") from None
    console.print(f"wrote {out} ({wave.size / bank.sample_rate:.1f} s)")


@app.command()
def listen(scene: str = typer.Argument(..., help="Scene id, e.g. cpu-test-00."),
           object_id: int = typer.Option(..., "--object", help="Object id (`savibench scenes show SCENE --objects` "
                                         "lists them; `--ids` labels them on the map)."),
           node: int = typer.Option(..., "--node", help="Receiver node."),
           heading: int = typer.Option(0, "--heading", help="Receiver heading 0..3 (0 faces +x, 1 +y)."),
           seconds: int = typer.Option(5, "--seconds", help="How many seconds to render."),
           split: str = typer.Option("test", "--split", help="Which third of the object's clip plays."),
           out: Path = typer.Option(..., "--out", help="Stereo WAV file (left, right)."),
           seed: int = SEED, sound_bank: str = SOUND_BANK) -> None:
    """Write the binaural audio the agent hears at a pose from a sounding object (for headphones)."""
    import numpy as np

    from savibench.sim.acoustics import binaural_rir
    from savibench.sim.audio import received_window
    from savibench.sim.scene import load_scene_by_id

    if seconds < 1:
        raise SavibenchError(f"--seconds {seconds} must be at least 1.")
    s = load_scene_by_id(scene)
    obj = s.object(object_id)
    clip = load_sound_bank(sound_bank, seed).clip(obj.category, split)
    rir = binaural_rir(s, obj.position, node, heading)
    wave = np.concatenate([received_window(clip, w % (clip.size // 16000), rir) for w in range(seconds)], axis=1)
    write_wav(out, wave.T)
    rms = np.sqrt((wave ** 2).mean(axis=1))
    left, right = 20 * np.log10(rms + 1e-12)
    console.print(f"wrote {out}: {obj.category} (object {object_id}) heard at node {node} heading {heading}, "
                  f"{seconds} s, RMS left {left:.1f} dB, right {right:.1f} dB")
