"""``savibench train`` (PPO, or DD-PPO under torchrun) with a live view, and ``savibench plot training``."""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import typer
from rich.console import Console, Group
from rich.live import Live
from rich.table import Table
from rich.text import Text

console = Console()
STOPS_AT_ONCE = 5.0  # mean episode steps below which the live view says the policy collapsed onto STOP


def _percent(value: float | None) -> str:
    return "-" if value is None else f"{value:.1%}"


def _number(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


class TrainingView:
    """The live view: counters, throughput, the latest update's episodes and losses, the latest validation."""

    def __init__(self, title: str, total_steps: int):
        self.title, self.total_steps = title, total_steps
        self.train: dict = {}
        self.val: dict = {}
        self.episode_steps: float | None = None  # mean length of the episodes that ended in the last update
        self.started = time.perf_counter()

    def add(self, record: dict) -> None:
        """Take a train or val record from the trainer."""
        if record["kind"] == "val":
            self.val = record
        else:
            if self.train and record.get("update_episodes"):
                self.episode_steps = (record["steps"] - self.train["steps"]) / record["update_episodes"]
            self.train = record

    def __rich__(self) -> Group:
        r = self.train
        if not r:
            return Group(Text(f"{self.title}: building scenes and episodes, then the first rollout "
                              f"({time.perf_counter() - self.started:.0f} s)"))
        remaining = (self.total_steps - r["steps"]) / max(r["steps_per_second"], 1e-9)
        rows = [("steps", f"{r['steps']:,} / {self.total_steps:,}", "success", _percent(r["success"])),
                ("steps/s", f"{r['steps_per_second']:,.0f}", "SPL", _percent(r["spl"])),
                ("updates", str(r["update"]), "episode reward", _number(r["reward"], 2)),
                ("episodes", f"{r['episodes']:,}", "policy loss", _number(r["policy_loss"])),
                ("val success", _percent(self.val.get("val_success")), "value loss", _number(r["value_loss"])),
                ("val SPL", _percent(self.val.get("val_spl")), "entropy", _number(r["entropy"]))]
        table = Table(title=self.title, show_header=False)
        for row in rows:
            table.add_row(*row)
        split = (f"waiting for env {r['env_seconds']:.1f} s, policy {r['act_seconds']:.1f} s, "
                 f"update {r['update_seconds']:.1f} s")
        lines = [table, Text(f"last update: {split}; about {remaining / 3600:.1f} h to go at this rate")]
        auxiliary = [f"{name} {_number(r.get(name))}" for name in r.get("auxiliary_losses", ())]
        if auxiliary:
            lines.append(Text("auxiliary losses: " + ", ".join(auxiliary)))
        if self.episode_steps is not None and self.episode_steps < STOPS_AT_ONCE:
            lines.append(Text(f"episodes last {self.episode_steps:.1f} steps: the policy STOPs almost at once "
                              "(PPO's collapse onto STOP; it may recover, and --stop-warmup N guards a new run "
                              "against it); each step is then an episode's first, so the env is slower",
                              style="yellow"))
        if r.get("stop_warmup"):
            lines.append(Text("stop warm-up: the policy cannot STOP; the trainer STOPs on goal view points, so "
                              "training success here is not the policy's own", style="yellow"))
        return Group(*lines)


def train_command(
    agent: str = typer.Option(..., "--agent", help="Learning agent plugin (see `savibench agents list`)."),
    task: str = typer.Option("unheard", "--task", help="Task name or TOML path; training uses its train split."),
    preset: str = typer.Option("cpu", "--preset", help="Training preset: cpu (lean networks) or paper (the "
                               "paper's widths); sets network sizes and the default budget."),
    steps: int = typer.Option(None, "--steps", help="Total env steps over all workers (default: the preset's)."),
    envs: int = typer.Option(None, "--envs", help="Envs per worker (default: the preset's)."),
    seed: int = typer.Option(0, "--seed", help="Seeds weights, action sampling, minibatch order, episode draws."),
    out: Path = typer.Option(..., "--out", help="Run directory: run.json, metrics.jsonl, checkpoint.pt, best.pt."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out from its last checkpoint (its "
                                "saved settings are used; --steps may raise the budget)."),
    episodes: int = typer.Option(None, "--episodes", help="Train-split episodes to generate (default: the task "
                                 "preset's count; fewer build fewer scenes)."),
    val_every: int = typer.Option(None, "--val-every", help="Updates between validation runs, 0 for none "
                                  "(default: the preset's)."),
    val_episodes: int = typer.Option(None, "--val-episodes", help="Val-split episodes per validation run."),
    device: str = typer.Option("cpu", "--device", help="Torch device of the policy (cpu, cuda)."),
    stop_warmup: int = typer.Option(0, "--stop-warmup", help="Env steps at the start in which the policy cannot "
                                    "STOP and the trainer STOPs for it on a goal view point (a privileged "
                                    "curriculum against collapsing onto STOP; results say so)."),
    init_from: Path = typer.Option(None, "--init-from", help="Start from this checkpoint's weights (an earlier "
                                   "stage of the same agent and preset); the budget counts its steps too."),
    freeze: list[str] = typer.Option([], "--freeze", help="A policy part that does not train (repeatable; the "
                                     "error for an unknown one lists the agent's parts)."),
    memory_size: int = typer.Option(None, "--memory-size", help="A memory policy's number of remembered steps "
                                    "(SAVi/SMT: 1 in stage 1, 150 in stage 2; default: the agent's)."),
    reinit: list[str] = typer.Option([], "--reinit", help="A policy part left freshly initialised with --init-from "
                                     "(repeatable)."),
    ablation: str = typer.Option(None, "--ablation", help="A named variant of the agent (savi: c-only, l-only, "
                                 "no-aggregation, gru, oracle-descriptor, random-category, off-policy), recorded "
                                 "with the run and its results."),
    stage_one_from: Path = typer.Option(None, "--stage-one-from", help="savi, smt: take stage 1 from this run "
                                        "(its finished RUN/stage-1, same task and preset) and train only stage 2 "
                                        "here; SAVi's ablations share the full model's stage 1 this way."),
    category_checkpoint: Path = typer.Option(None, "--category-checkpoint", help="savi: the pretrained category "
                                             "predictor (a `savibench data train --module category` best.pt; "
                                             "default: the shipped one)."),
    threads: int = typer.Option(None, "--threads", help="Torch threads of the policy (default: one per core, "
                                "split between torchrun workers). Give 1 when another job shares a 2-core machine: "
                                "threads that wait for a busy core cost more than they compute."),
) -> None:
    """Train a learning agent with PPO; under `torchrun --nproc_per_node=P` with DD-PPO over P workers.

    A two-stage agent (savi, smt) trains both stages when no stage option (--memory-size, --init-from, --freeze,
    --reinit) is given: stage 1 (memory 1) on half of --steps in OUT/stage-1, stage 2 from its best checkpoint in
    OUT, the final budget counting both; with --stage-one-from RUN, only stage 2, from RUN's stage 1."""
    import dataclasses

    from savibench.agents import get_plugin
    from savibench.errors import check_at_least
    from savibench.train.distributed import Workers
    from savibench.train.stages import stage_one_result, stage_runs
    from savibench.train.trainer import TrainConfig, Trainer

    for option, value, minimum in (("--steps", steps, 1), ("--envs", envs, 1), ("--seed", seed, 0),
                                   ("--episodes", episodes, 1), ("--val-every", val_every, 0),
                                   ("--val-episodes", val_episodes, 1), ("--stop-warmup", stop_warmup, 0),
                                   ("--threads", threads, 1)):
        check_at_least(option, value, minimum)
    config = TrainConfig(agent=agent, task=task, preset=preset, steps=steps, num_envs=envs, seed=seed,
                         episodes=episodes, val_every=val_every, val_episodes=val_episodes, device=device,
                         stop_warmup=stop_warmup, init_from=str(init_from) if init_from else None,
                         freeze=tuple(freeze), reinit=tuple(reinit), memory_size=memory_size, ablation=ablation,
                         category_checkpoint=str(category_checkpoint) if category_checkpoint else None)
    workers = Workers.from_environment(device)
    if threads is not None:
        import torch

        torch.set_num_threads(threads)
    try:
        runs = stage_runs(config, out, get_plugin(agent).load(), stage_one_from)
        for index, (stage_config, stage_out) in enumerate(runs):
            if index:
                stage_config = dataclasses.replace(stage_config, init_from=stage_one_result(runs[0][1]))
            stage = f"stage {index + 1} of {len(runs)}: " if len(runs) > 1 else ""
            _train_run(Trainer(stage_config, stage_out, resume=resume, workers=workers), stage_out, stage)
    finally:
        workers.close()


def _train_run(trainer, out: Path, stage: str) -> None:
    """Run one trainer to its budget with a live view (or plain lines in a log)."""
    resolved, workers = trainer.config, trainer.workers
    title = (f"{stage}{resolved.agent}{'/' + resolved.ablation if resolved.ablation else ''} on {trainer.task_name} "
             f"({resolved.preset} preset, {workers.world_size} worker{'s' if workers.distributed else ''} x "
             f"{resolved.num_envs} envs, seed {resolved.seed})")
    view = TrainingView(title, resolved.steps)
    main = workers.is_main
    if trainer.steps >= resolved.steps:
        if main:
            console.print(f"{out} is already trained to {trainer.steps:,} steps; raise --steps to continue it.")
        return
    if trainer.update and main:
        console.print(f"resuming {out} after update {trainer.update} ({trainer.steps:,} steps)")
    quiet = not main or bool(os.environ.get("SAVIBENCH_NO_PROGRESS"))
    if quiet or console.is_terminal:
        with contextlib.nullcontext() if quiet else Live(view, console=console, refresh_per_second=2):
            trainer.run(on_record=view.add)
    else:  # a log, not a terminal: a live view would print nothing until the end
        _train_logged(trainer, view, f"training {resolved.agent} on {trainer.task_name}", resolved.steps)
    if main:
        if quiet or not console.is_terminal:
            console.print(view.__rich__())
        console.print(f"wrote {out / 'checkpoint.pt'}, {out / 'metrics.jsonl'}"
                      + (f", {out / 'best.pt'}" if (out / "best.pt").exists() else ""))


def _train_logged(trainer, view: TrainingView, description: str, total_steps: int) -> None:
    """Run the trainer with progress as plain lines: the library's first-use builds, then the updates."""
    from savibench.progress import progress

    with progress(console) as bar:
        task = bar.add_task(description, total=total_steps, completed=trainer.steps)

        def on_record(record: dict) -> None:
            view.add(record)
            if record["kind"] != "val":
                bar.update(task, completed=record["steps"], success=_percent(record["success"]),
                           rate=f"{record['steps_per_second']:,.0f} steps/s")
            else:
                bar.update(task, val_success=_percent(record.get("val_success")))

        trainer.run(on_record=on_record)


def plot_training_command(
    run_dirs: list[Path] = typer.Argument(..., help="Run directories written by `savibench train --out RUN_DIR`; "
                                          "several are overlaid in one figure."),
    out: Path = typer.Option(None, "--out", help="PNG to write (default RUN_DIR/training.png; required for several "
                             "runs)."),
) -> None:
    """Learning curves of a training run (success, SPL, reward, losses, entropy, throughput), or of several
    runs overlaid (success, SPL, reward, episode length)."""
    from savibench.errors import SavibenchError
    from savibench.train.curves import plot_runs, plot_training

    if len(run_dirs) == 1:
        console.print(f"wrote {plot_training(run_dirs[0], out)}")
        return
    if out is None:
        raise SavibenchError("several run directories make one figure; say where with --out FILE.png.")
    console.print(f"wrote {plot_runs(run_dirs, out)}")
