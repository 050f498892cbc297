"""``savibench tasks``, ``savibench episodes`` and ``savibench agents``: what there is to run."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.markup import escape
from rich.table import Column, Table

from savibench.errors import SavibenchError

console = Console()
tasks_app = typer.Typer(help="List and show task files.", no_args_is_help=True)
episodes_app = typer.Typer(help="Generate episode datasets.", no_args_is_help=True)
agents_app = typer.Typer(help="List installed agent plugins; export a checkpoint's weights as float16.",
                         no_args_is_help=True)


@tasks_app.command("list")
def list_tasks() -> None:
    """List the task files."""
    from savibench.tasks import load_task, task_names

    table = Table("task", "scenes", "sounds", "distractors", "episodes", "observations", "description")
    for name in task_names():
        t = load_task(name)
        table.add_row(t.name, t.scene_split, t.sound_split, t.distractors, str(t.episodes), ", ".join(t.observations),
                      t.description)
    console.print(table)


@tasks_app.command("show")
def show_task(name: str = typer.Argument(..., help="Task name or path to a TOML file.")) -> None:
    """Show one task's settings."""
    from savibench.tasks import load_task

    t = load_task(name)
    table = Table("key", "value", title=f"task {t.name} ({t.path})")
    for key, value in vars(t).items():
        table.add_row(key, ", ".join(value) if isinstance(value, tuple) else str(value))
    console.print(table)


@episodes_app.command("generate")
def generate(split: str = typer.Option("test", "--split", help="train, val or test."),
             preset: str = typer.Option("cpu", "--preset", help="Scene preset."),
             count: int = typer.Option(None, "--count", help="Episodes (default: the split's official count)."),
             seed: int = typer.Option(0, "--seed", help="Generator seed."),
             distractors: str = typer.Option("none", "--distractors",
                                             help="Distractor set: none, train, val or test."),
             sound_bank: str = typer.Option(None, "--sound-bank", help="Your own sound bank (SoundSpaces layout).")
             ) -> None:
    """Generate an episode dataset into the cache as habitat's gzipped JSON; prints the file's path
    (``episodes/GENERATOR/PRESET/SPLIT-VARIANT-COUNT/SPLIT.json.gz``, ``SPLIT-seedN.json.gz`` for ``--seed N``)."""
    from savibench.cli.scenes import progress
    from savibench.envs.runtime import episodes_cache_key
    from savibench.episodes import EPISODE_COUNTS, episodes_path, generate_episodes, save_episodes
    from savibench.sim.presets import SPLIT_SIZES, check_split, get_preset
    from savibench.sim.scene import build_scenes

    check_split(split)
    get_preset(preset)
    names = None
    if distractors != "none":
        from savibench.sim.sounds import load_sound_bank

        names = load_sound_bank(sound_bank).distractor_names(check_split(distractors))
    total = count or EPISODE_COUNTS[preset][split]
    variant = f"distractor-{distractors}" if names else "plain"
    with progress() as bar:
        task = bar.add_task(f"scenes of {preset} {split}", total=SPLIT_SIZES[split])
        build_scenes(split, preset, on_done=lambda _: bar.advance(task))
        gen = bar.add_task("episodes per scene", total=SPLIT_SIZES[split])
        episodes, meta = generate_episodes(split, preset, total, seed, names, variant,
                                           on_scene=lambda _: bar.advance(gen))
    path = episodes_path(preset, split, episodes_cache_key(variant, names or [], total))
    if seed != 0:
        path = path.with_name(f"{split}-seed{seed}.json.gz")
    save_episodes(path, episodes, meta)
    console.print(f"wrote {len(episodes)} episodes to {path}")


@agents_app.command("list")
def list_agents(as_json: bool = typer.Option(False, "--json", help="Print the plugins as a JSON list instead.")
                ) -> None:
    """Installed agents: name, distribution, version, observations, privileged keys, checkpoint."""
    import json

    from savibench.agents import find_agents

    rows = [_agent_row(name, plugin) for name, plugin in find_agents().items()]
    if as_json:
        print(json.dumps(rows, indent=1))
        return
    # Names are what users type: their column is never shortened; the others wrap, and fold long words
    # rather than cut them.
    width = max([len("agent"), *(len(row["name"]) for row in rows)])
    table = Table(Column("agent", no_wrap=True, min_width=width),
                  *(Column(header, overflow="fold") for header in ("distribution", "version", "observations",
                                                                    "privileged", "trains", "checkpoint")))
    for row in rows:
        if row["error"]:
            table.add_row(row["name"], row["distribution"], row["distribution_version"], "-", "-", "-",
                          "[red]failed[/]")
            continue
        table.add_row(row["name"], row["distribution"], f"{row['distribution_version']} (agent {row['version']})",
                      ", ".join(row["observation_keys"]) or "-", ", ".join(row["privileged_keys"]) or "-",
                      "yes" if row["trains"] else "no", _checkpoint_cell(row))
    console.print(table)
    for row in rows:
        if row["error"]:
            console.print(f"[red]{escape(row['error'])}[/]", highlight=False)


def _agent_row(name: str, plugin) -> dict:
    """What `agents list` shows of one plugin; ``error`` is its load failure, if any."""
    row = {"name": name, "distribution": plugin.distribution, "distribution_version": plugin.distribution_version,
           "version": None, "observation_keys": [], "privileged_keys": [], "trains": False,
           "shipped_checkpoint": False, "task_checkpoints": [], "error": None}
    try:
        cls = plugin.load()
    except SavibenchError as exc:
        return {**row, "error": str(exc)}
    return {**row, "version": str(cls.version), "observation_keys": list(cls.observation_keys),
            "privileged_keys": list(cls.privileged_keys), "trains": bool(getattr(cls, "trains", False)),
            "shipped_checkpoint": bool(getattr(cls, "default_checkpoint", None)),
            "task_checkpoints": sorted(getattr(cls, "task_checkpoints", None) or {})}


def _checkpoint_cell(row: dict) -> str:
    """'shipped' for default weights, and the tasks with weights of their own: 'shipped (distractor: own)'."""
    own = f"{', '.join(row['task_checkpoints'])}: own" if row["task_checkpoints"] else ""
    if row["shipped_checkpoint"]:
        return f"shipped ({own})" if own else "shipped"
    return own or "-"


@agents_app.command("export")
def export_agent_weights(
    checkpoint: Path = typer.Argument(..., help="A checkpoint written by `savibench train` or `savibench data train` "
                                      "(RUN_DIR/best.pt, or RUN_DIR or RUN_DIR/checkpoint.pt for the latest)."),
    out: Path = typer.Option(..., "--out", help="File to write: the policy in float16 with the run's header."),
) -> None:
    """Export a trained policy (or a goal descriptor network of `savibench data train`) for shipping: float16
    weights, no optimizer state (evaluates, cannot resume)."""
    from savibench.train import supervised
    from savibench.train.checkpoint import export_weights, read_checkpoint_file, stage_steps

    _, raw = read_checkpoint_file(checkpoint, "savibench train")
    try:
        if isinstance(raw, dict) and raw.get("format") == supervised.FORMAT:
            payload = supervised.export_module_weights(checkpoint, out)
            console.print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB): the {payload['objective']} predictor "
                          f"({payload['preset']} width), epoch {payload['epoch']}")
            return
        payload = export_weights(checkpoint, out)
    except OSError as exc:
        raise SavibenchError(f"cannot write {str(out)!r} ({exc.strerror or exc}); choose a writable --out.") from None
    counts = stage_steps(payload)  # a later stage's budget counts every stage, as evaluation records it
    steps = f"{sum(counts):,} env steps"
    if len(counts) > 1:
        steps += f" over {len(counts)} stages ({' + '.join(f'{count:,}' for count in counts)})"
    console.print(f"wrote {out} ({out.stat().st_size / 1e6:.2f} MB): {payload['agent']} trained on "
                  f"{payload['task']} ({payload['preset']} preset), {steps}")
