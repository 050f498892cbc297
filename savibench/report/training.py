"""The report's training curves: every learning agent's committed run on the current homes and acoustics, on one
figure, with a table of how far each run got and its last validation Success.

A run is a folder under ``runs/`` named with the simulator's versions (``-g4a2-``, as ``savibench reproduce``
names them) whose ``run.json`` (its own, or its ``stage-1``'s for a two-stage run whose stage 2 has not begun)
was written by ``savibench train`` (a budget in env steps; offline ``savibench data train`` runs count epochs
and are left out). Curves and numbers come from the committed ``metrics.jsonl`` files alone.
"""

from __future__ import annotations

from pathlib import Path

from savibench.report.navigation import markdown_table
from savibench.report.sections import Figure
from savibench.report.sources import Sources
from savibench.sim.acoustics import versions_text

COLUMNS = ("Run", "Agent", "Task", "Env steps trained", "Validation Success (last)", "Wall time")


def _stage_configs(run: Path) -> list[tuple[Path, dict]]:
    """The (folder, configuration) of the run's stages that ``savibench train`` wrote, in order: ``stage-1`` (if
    any), then the run (:func:`~savibench.train.stages.stage_folders`)."""
    from savibench.train.stages import stage_folders

    stages = [(folder.path, (folder.header() or {}).get("config") or {}) for folder in stage_folders(run)]
    return [(folder, config) for folder, config in stages if "steps" in config]


def training_runs(sources: Sources) -> list[Path]:
    """The committed RL training runs made on the current homes and acoustics, by name."""
    from savibench.reproduce import simulator_tag

    runs = sources.runs()
    tag = f"-{simulator_tag()}-"
    if not runs.is_dir():
        return []
    return sorted(run for run in runs.iterdir() if run.is_dir() and tag in run.name and _stage_configs(run))


def run_config(run: Path) -> dict:
    """The training configuration of a run of :func:`training_runs` (its latest stage's)."""
    return _stage_configs(run)[-1][1]


_TASK_LINES = {"unheard": "-", "distractor": "--", "heard": ":"}


def run_style(config: dict) -> dict:
    """A run's line in the training figure: its agent's colour (:func:`~savibench.figures.agent_color`, as in
    every figure), dashed when trained on distractor, fainter for each further training seed."""
    from savibench.figures import agent_color
    from savibench.leaderboard import entry_label

    agent = entry_label({"agent": config.get("agent", "?"), "variant": config.get("ablation"),
                         "perfect_stopping": False})
    return {"color": agent_color(agent), "linestyle": _TASK_LINES.get(config.get("task"), "-."),
            "alpha": max(0.4, 1.0 - 0.3 * int(config.get("seed") or 0))}


def _recorded_stages(stages: list[tuple[Path, dict]]) -> list[dict]:
    """The earlier stages the run's latest ``run.json`` records (their env steps behind its weights)."""
    from savibench.train.run_dir import RunDirectory

    return (RunDirectory(stages[-1][0]).header() or {}).get("stages") or []


def _shared_stages(recorded: list[dict], stages: list[tuple[Path, dict]]) -> list[dict]:
    """The ``recorded`` stages that were trained in another run's folder (an ablation's stage 1, shared with the
    full model's run): their records, as the run's header keeps them."""
    return recorded[:max(0, len(recorded) - (len(stages) - 1))]


def _validation_cell(record: dict) -> str:
    """'8.0% [2.2, 19.2] of 50 at 716,800 steps': the last validation's Success with its exact (Clopper-Pearson)
    95 % interval over its episodes, which are few (the trainer's val runs)."""
    from scipy.stats import binomtest

    episodes = int(record["val_episodes"])
    interval = binomtest(round(record["val_success"] * episodes), episodes).proportion_ci(0.95)
    return (f"{record['val_success']:.1%} [{interval.low * 100:.1f}, {interval.high * 100:.1f}] of {episodes} at "
            f"{record['steps']:,} steps")


def _stage_one_note(recorded: list[dict], stages: list[tuple[Path, dict]]) -> str:
    """'; stage 1 counted at the 716,800 steps of the checkpoint stage 2 started from, of 1,001,472 trained' when
    stage 2 began before the run's own stage 1's last update (from its best checkpoint), else ''."""
    from savibench.train.run_dir import RunDirectory

    trained = RunDirectory(stages[0][0]).trained_steps()
    if not recorded or int(recorded[0]["steps"]) >= trained:
        return ""
    return (f"; stage 1 counted at the {int(recorded[0]['steps']):,} steps of the checkpoint stage 2 started from, "
            f"of {trained:,} trained")


def _row(run: Path, train: list[dict], val: list[dict]) -> list[str]:
    from savibench.train.run_dir import RunDirectory

    stages = _stage_configs(run)
    config = stages[-1][1]
    recorded = _recorded_stages(stages)
    shared = _shared_stages(recorded, stages)
    budget = sum(int(stage["steps"]) for stage in shared) + sum(int(c["steps"]) for _, c in stages)
    count = len(shared) + len(stages)
    done = f"{train[-1]['steps'] if train else 0:,} of {budget:,}"
    if count > 1:
        trained = sum(int(stage["steps"]) for stage in shared)
        note = (f"; stage 1 shared, counted at the {trained:,} steps of the checkpoint stage 2 started from"
                if shared else _stage_one_note(recorded, stages))
        final_stage, final_config = stages[-1]
        finished = RunDirectory(final_stage).trained_steps() >= int(final_config["steps"])
        done += f" over both stages ({'both done' if finished else f'in stage {count} of 2'}{note})"
    elif stages[0][0] != run:
        done += " in stage 1 of 2"
    last = val[-1] if val else None
    validation = _validation_cell(last) if last else "not yet"
    hours = sum(RunDirectory(folder).wall_seconds() for folder, _ in stages) / 3600
    shared_hours = sum(float(stage.get("wall_seconds", 0.0)) for stage in shared) / 3600
    wall = f"{hours + shared_hours:.1f} h" + (f" (of which stage 1, shared: {shared_hours:.1f} h)" if shared else "")
    agent = config.get("agent", "?") + (f" ({config['ablation']})" if config.get("ablation") else "")
    return [f"`runs/{run.name}`", agent, config.get("task", "?"), done, validation, wall]


def _metrics(run: Path) -> tuple[list[dict], list[dict], list[int]] | None:
    """The run's records over its stages (:func:`~savibench.train.curves.read_run_metrics`); None before its
    first update."""
    from savibench.errors import SavibenchError
    from savibench.train.curves import read_run_metrics

    try:
        return read_run_metrics(run)
    except SavibenchError:
        return None


def training_section(sources: Sources) -> tuple[list[str], list[Figure]]:
    """The training curves of :func:`training_runs`, and a table of each run's progress."""
    from savibench.reproduce import simulator_tag
    from savibench.train.curves import plot_runs

    lines = [f"## Training curves on the current homes ({versions_text()})", ""]
    found = [(run, metrics) for run in training_runs(sources) if (metrics := _metrics(run)) is not None]
    if not found:
        return [*lines, "No training run on the current homes is committed under `runs/`.", ""], []
    runs = [run for run, _ in found]
    name = f"training_{simulator_tag()}.png"
    presets = ", ".join(sorted({str(run_config(run).get("preset", "?")) for run in runs}))
    title = (f"Training runs on {versions_text()}, {presets} preset (the name's -sN: training seed N): means over "
             "training episodes; validation Success")
    styles = [run_style(run_config(run)) for run in runs]
    figure = Figure(name, lambda out: plot_runs(runs, out, labels=[run.name for run in runs], title=title,
                                                styles=styles))
    lines += [f"Every committed training run of a learning agent on these homes (`runs/*-{simulator_tag()}-*`), "
              "from its `metrics.jsonl`: the first four panels are means over the training episodes that ended in "
              "each update (trailing over a twentieth of the run), the last the validation Success the trainer "
              "measured every 50 updates on 50 val episodes (in the table the last one, with its exact binomial 95 % "
              "interval: 50 episodes tell little). A two-stage run reads as one curve over both stages. "
              "Runs still training show how far they are; wall times were mostly taken on 2 shared cores, beside "
              "other runs.", "", f"![training curves on {versions_text()}](figures/{name})", "",
              *markdown_table(COLUMNS, [_row(run, train, val) for run, (train, val, _) in found]), ""]
    return lines, [figure]
