"""``savibench bench``: speed and size benchmarks that print their figures (never timed tests)."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

app = typer.Typer(help="Benchmarks: scene build, audio, env stepping, training, room acoustics; observation "
                  "diagnostics.", no_args_is_help=True)
console = Console()


def _single_thread() -> None:
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    threadpool_limits(1)


@app.command()
def scenes(preset: str = typer.Option("cpu", "--preset", help="Scene preset."),
           count: int = typer.Option(3, "--scenes", help="How many test scenes to build.")) -> None:
    """Median build seconds per scene (geometry, graph, views) and cache MB, on one core."""
    from savibench.bench.scenes_bench import run_scenes_bench
    from savibench.sim.presets import get_preset
    from savibench.sim.render import ray_backend

    get_preset(preset)
    _single_thread()
    with console.status(f"building {count} {preset} scenes from scratch on one core"):
        r = run_scenes_bench(preset, scenes=count)
    table = Table("figure", "median", title=f"scene build, preset {preset}, {count} scenes, ray backend "
                  f"{ray_backend()}, 1 core")
    for key in ("geometry", "graph", "views", "total"):
        table.add_row(f"{key} (s)", f"{r[key]:.2f}")
    table.add_row("cache (MB)", f"{r['cache_mb']:.1f}")
    table.add_row("nodes", f"{r['nodes']:.0f}")
    console.print(table)


@app.command()
def audio(envs: int = typer.Option(16, "--envs", help="Envs in the batch."),
          repeats: int = typer.Option(20, "--repeats", help="Timed steps per path."),
          scenes: int = typer.Option(2, "--scenes", help="cpu test scenes for the acoustic precompute figures.")
          ) -> None:
    """A sounding step's audio vs SoundSpaces' recipe; acoustic precompute seconds and cache MB per scene."""
    import os
    import time

    from savibench.bench.audio_bench import run_audio_bench
    from savibench.sim.acoustics import SceneAcoustics
    from savibench.sim.scene import load_scene

    _single_thread()
    with console.status("timing audio paths"):
        r = run_audio_bench(num_envs=envs, repeats=repeats)
    table = Table("figure", "value", title=f"sounding step audio, {envs} envs, 1 core (reference: {r['reference']})")
    table.add_row("reference ms/step (batch)", f"{r['reference_ms']:.2f}")
    for case in ("miss", "typical", "hit"):
        table.add_row(f"savibench {case} ms/step", f"{r[f'savibench_{case}_ms']:.2f}  ({r[f'speedup_{case}']:.2f}x)")
    table.add_row("max relative error", f"{r['max_relative_error']:.2g}")
    table.add_row("max absolute error (log1p)", f"{r['max_absolute_error']:.2g} (matches: {r['matches_reference']})")
    seconds, sizes = [], []
    for index in range(scenes):
        scene = load_scene("test", index, "cpu")
        start = time.perf_counter()
        acoustics = SceneAcoustics(scene)
        path = acoustics.save()
        seconds.append(time.perf_counter() - start)
        sizes.append(os.path.getsize(path) / 1e6)
    table.add_row("acoustic precompute s/scene (median)", f"{sorted(seconds)[len(seconds) // 2]:.2f}")
    table.add_row("acoustic cache MB/scene (median)", f"{sorted(sizes)[len(sizes) // 2]:.2f}")
    console.print(table)


@app.command()
def env(envs: int = typer.Option(64, "--envs", help="Episodes in the vector env."),
        sounding_steps: int = typer.Option(640, "--sounding-steps", help="Steps timed in the all-sounding case.")
        ) -> None:
    """Steps/s with random actions: single vs vector env, unheard mix vs all steps sounding; peak memory."""
    from savibench.bench.env_bench import run_env_bench

    _single_thread()
    with console.status("timing env steps (builds test scenes on first use)"):
        r = run_env_bench(num_envs=envs, sounding_steps=sounding_steps)
    table = Table("case", "steps/s", "steps per CPU-s",
                  title=f"env stepping, random actions, 1 core, vector env of {envs}")
    for key in ("single_mix", "vector_mix", "single_sounding", "vector_sounding"):
        table.add_row(key.replace("_", " "), f"{r[key]:,.0f}", f"{r[f'{key}_cpu']:,.0f}")
    table.add_row("peak memory (MB)", f"{r['peak_memory_mb']:,.0f}", "")
    console.print(table)
    for mix, top in r["top"].items():
        console.print(f"where the vector {mix} time goes: " + ", ".join(f"{name} {share:.0%}" for name, share in top))
    stages = ", ".join(f"{name} {share:.0%}" for name, share in r["stages"].items())
    console.print(f"vector sounding step by stage: {stages}")


@app.command()
def train(agent: str = typer.Option("chen", "--agent", help="Learning agent plugin."),
          preset: str = typer.Option("cpu", "--preset", help="Training preset: cpu or paper."),
          envs: int | None = typer.Option(None, "--envs", help="Envs in the rollout (default: the preset's)."),
          episodes: int = typer.Option(4, "--episodes", help="Train episodes (one train scene each, up to 59)."),
          updates: int = typer.Option(3, "--updates", help="Timed PPO updates (after 2 warm-up updates)."),
          threads: int = typer.Option(2, "--threads", help="Torch threads (cores)."),
          stage: int | None = typer.Option(None, "--stage", help="A two-stage agent's stage (savi, smt: 1 memory 1, "
                                           "encoders train; 2 memory 150, encoders frozen; default 2)."),
          memory_size: int | None = typer.Option(None, "--memory-size", help="Steps a two-stage agent remembers, "
                                                 "instead of its stage's (stage 2 with 1: the memory's cost left "
                                                 "out).")) -> None:
    """End-to-end training steps/s (env + rollout + update), time shares, peak memory, FLOPs per step vs peak."""
    from savibench.bench.train_bench import run_train_bench

    with console.status(f"timing {agent} training updates, {preset} preset (builds train scenes on first use)"):
        r = run_train_bench(agent=agent, preset=preset, num_envs=envs, episodes=episodes, updates=updates,
                            threads=threads, stage=stage, memory_size=memory_size)
    staged = f" stage {r['stage']} (memory {r['memory_size']})," if r.get("stage") else ""
    unit = "steps" if r["decisions_per_second"] is None else "decisions"
    table = Table("figure", "value", title=f"{agent} training,{staged} {preset} preset, {r['num_envs']} envs x "
                  f"{r['rollout_steps']} {unit} per update, {episodes} train episodes, {threads} threads")
    table.add_row("end-to-end steps/s", f"{r['steps_per_second']:,.0f}")
    if r["decisions_per_second"] is not None:
        table.add_row("policy decisions/s (each an option of env steps)", f"{r['decisions_per_second']:,.1f}")
    for name, label in (("env", "waiting for the env worker"), ("act", "policy in rollout"), ("update", "PPO update")):
        table.add_row(f"time {label}", f"{r['shares'][name]:.0%}")
    shares = r["shares"]
    table.add_row("env worker busy (overlaps the policy)", f"{shares['env_busy']:.0%}")
    table.add_row("steps/s of the env alone", f"{r['steps_per_second'] / max(shares['env_busy'], 1e-9):,.0f}")
    table.add_row("steps/s of the learner alone (rollout policy + update)",
                  f"{r['steps_per_second'] / max(shares['act'] + shares['update'], 1e-9):,.0f}")
    table.add_row("policy parameters", f"{r['parameters']:,}")
    table.add_row("policy MFLOP per env step", f"{r['flops_per_step'] / 1e6:.1f}")
    table.add_row("achieved GFLOP/s (whole loop / in policy)", f"{r['achieved_gflops']:.2f} / {r['policy_gflops']:.2f}")
    table.add_row("matmul peak GFLOP/s", f"{r['matmul_peak_gflops']:.1f}")
    table.add_row("peak memory, learner (MB)", f"{r['peak_memory_mb']:,.0f}")
    table.add_row("peak memory, env worker incl. pages shared with the learner (MB)",
                  f"{r['worker_peak_memory_mb']:,.0f}")
    if r["temporal_gap"] is not None:
        table.add_row(f"temporal gap: sounding steps the policy did not hear ({r['gap_episodes']} val episodes)",
                      f"{r['temporal_gap']:.0%}")
    console.print(table)
    console.print("where one update's time goes: " + ", ".join(f"{name} {share:.0%}" for name, share in r["top"]))


@app.command()
def cues(task: str = typer.Option("unheard", "--task", help="Task name or TOML path."),
         split: str = typer.Option("val", "--split", help="Split whose episodes are walked."),
         episodes: int = typer.Option(100, "--episodes", help="Episodes of the split to draw from."),
         steps: int = typer.Option(3000, "--steps", help="Random movements per env."),
         envs: int = typer.Option(16, "--envs", help="Envs walked together."),
         out: Path = typer.Option(None, "--out", help="Also draw the ILD histograms and level vs distance here (PNG).")
         ) -> None:
    """What a sounding spectrogram says about the goal: the ILD per oracle action and level per distance."""
    from savibench.bench.cues import plot_cues, run_cue_bench

    _single_thread()
    with console.status(f"walking {envs} envs x {steps} random movements on {task} / {split}"):
        r = run_cue_bench(task=task, split=split, episodes=episodes, steps=steps, num_envs=envs)
    console.print(f"{r['sounding']:,} sounding steps of {r['steps']:,} random movements ({task}, {split} split)")
    table = Table("oracle's next action", "ILD 3-8 kHz mean (dB)", "sd (dB)", "steps",
                  title="interaural level difference (left minus right) by the oracle's next action")
    for name, (mean, sd, count) in r["ild_by_action"].items():
        table.add_row(name, f"{mean:+.2f}", f"{sd:.2f}", f"{count:,}")
    console.print(table)
    console.print("LEFT vs RIGHT separation d': " + ", ".join(
        f"{where} {part['d_prime']:.2f} ({part['steps']:,} steps)" for where, part in r["by_room"].items()))
    console.print("share of sounding steps 0 (the goal's room or open area), 1 and 2+ openings from the goal: "
                  + ", ".join(f"{k}: {share:.1%}" for k, share in r["openings"].items()))
    console.print("share of sounding steps per ILD band: "
                  + ", ".join(f"{lo:+.0f}..{hi:+.0f} dB {share:.0%}" for lo, hi, share in r["ild_bands"]))
    table = Table("geodesic distance (m)", "level mean (dB)", "sd (dB)", "steps",
                  title=f"received level by distance (correlation {r['level_distance_correlation']:+.2f})")
    for lo, hi, mean, sd, count in r["level_by_distance"]:
        table.add_row(f"{lo:.0f}-{hi:.0f}", f"{mean:.1f}", f"{sd:.1f}", f"{count:,}")
    console.print(table)
    if out is not None:
        console.print(f"wrote {plot_cues(r, out)}")


@app.command()
def probe(task: str = typer.Option("unheard", "--task", help="Task name or TOML path."),
          split: str = typer.Option("val", "--split", help="Split the probe is scored on (it trains on train)."),
          preset: str = typer.Option("cpu", "--preset", help="Training preset whose audio CNN is probed."),
          train_steps: int = typer.Option(1200, "--train-steps", help="Random-walk steps per env on the train split."),
          test_steps: int = typer.Option(300, "--test-steps", help="Random-walk steps per env on --split."),
          epochs: int = typer.Option(8, "--epochs", help="Passes over the train steps."),
          envs: int = typer.Option(32, "--envs", help="Envs walked together.")) -> None:
    """How much goal direction an audio CNN reads from one sounding step, trained with the oracle's labels."""
    from savibench.bench.probe import run_probe_bench

    with console.status(f"walking and fitting the {preset} audio CNN on {task} (train -> {split})"):
        r = run_probe_bench(task=task, test_split=split, preset=preset, train_steps=train_steps,
                            test_steps=test_steps, epochs=epochs, num_envs=envs)
    table = Table("epoch", "train loss", "oracle's next move", "goal bearing quadrant",
                  title=f"{preset} audio CNN probe: {r['train_samples']:,} train-split sounding steps, accuracy on "
                  f"{r['test_samples']:,} {split} steps (unseen homes)")
    for epoch, h in enumerate(r["history"], 1):
        table.add_row(str(epoch), f"{h['loss']:.3f}", f"{h['action']:.1%}", f"{h['quadrant']:.1%}")
    table.add_row("majority", "-", f"{r['baseline']['action']:.1%}", f"{r['baseline']['quadrant']:.1%}")
    console.print(table)


@app.command()
def imitation(agent: str = typer.Option("chen", "--agent", help="Learning agent plugin."),
              task: str = typer.Option("unheard", "--task", help="Task name or TOML path."),
              preset: str = typer.Option("cpu", "--preset", help="Training preset (network widths)."),
              steps: int = typer.Option(200_000, "--steps", help="Supervised env steps."),
              episodes: int = typer.Option(None, "--episodes", help="Train-split episodes (default: the task's "
                                           "count for its scene preset)."),
              val_episodes: int = typer.Option(100, "--val-episodes", help="Val episodes for the final figures."),
              mix: float = typer.Option(0.5, "--mix", help="Share of steps that follow the policy's own action."),
              ramp: int = typer.Option(200, "--ramp", help="Updates over which that share rises from 0 to --mix.")
              ) -> None:
    """The ceiling of an agent's network on its observations: DAgger imitation of the oracle, then val figures."""
    from savibench.bench.imitation import run_imitation_bench

    _single_thread()
    with console.status(f"imitating the oracle with {agent} ({preset}) for {steps:,} steps on {task}"):
        r = run_imitation_bench(agent=agent, task=task, preset=preset, steps=steps, episodes=episodes,
                                val_episodes=val_episodes, mix=mix, ramp=ramp)
    table = Table("figure", "value", title=f"{agent} ({preset}) imitating the oracle on {task}: {r['steps']:,} "
                  f"steps, {r['updates']} updates, own actions {r['reached_mix']:.0%} at the end, 1 core")
    table.add_row("final cross-entropy", f"{r['final_loss']:.3f}")
    for name, figures in r["agreement"].items():
        if figures["steps"]:
            table.add_row(f"agreement with the oracle, {name} val steps ({figures['steps']:,}, own actions "
                          f"{r['mix']:.0%})",
                          f"{figures['accuracy']:.1%} (majority action {figures['majority']:.1%})")
            if figures["turn_accuracy"] is not None:
                table.add_row(f"  where the oracle turns, {name}", f"{figures['turn_accuracy']:.1%}")
    table.add_row(f"val Success / SPL ({r['val_episodes']} episodes)", f"{r['success']:.1%} / {r['spl']:.1%}")
    table.add_row("val DTG (m)", f"{r['dtg']:.2f}")
    console.print(table)


@app.command()
def descriptor(location: Path = typer.Option(..., "--location", help="Location predictor checkpoint (RUN_DIR/best.pt "
                                             "of `savibench data train --module location`)."),
               category: Path = typer.Option(..., "--category", help="Category predictor checkpoint (`savibench data "
                                             "train --module category`)."),
               task: str = typer.Option("unheard", "--task", help="Task name or TOML path."),
               split: str = typer.Option("test", "--split", help="Split whose episodes are walked."),
               episodes: int = typer.Option(100, "--episodes", help="Episodes to walk."),
               walker: str = typer.Option("oracle", "--walker", help="Agent plugin that walks them."),
               out: Path = typer.Option(None, "--out", help="PNG of error and accuracy against distance."),
               json_out: Path = typer.Option(None, "--json", help="Write the figures as JSON too.")) -> None:
    """The goal descriptor as an agent walks: location error and category accuracy, per step and with f_λ."""
    import json

    from savibench.bench.descriptor import plot_descriptor, run_descriptor_bench
    from savibench.errors import check_at_least

    check_at_least("--episodes", episodes, 1)
    with console.status(f"walking {episodes} {task} {split} episodes with {walker}"):
        r = run_descriptor_bench(str(location), str(category), task, split, episodes, walker)
    table = Table("", "steps", "location error (m)", r["baseline"] + " (m)", "category accuracy",
                  title=f"goal descriptor, {task} {split}, {r['episodes']} episodes walked by {walker}")
    for kind in ("per_step", "aggregated"):
        s = r[kind]
        table.add_row(kind.replace("_", " "), f"{s['steps']:,}", f"{s['location_error_m']:.2f}",
                      f"{s['baseline_error_m']:.2f}", f"{s['category_accuracy']:.1%}")
    console.print(table)
    if out is not None:
        console.print(f"wrote {plot_descriptor(r, out)}")
    if json_out is not None:
        json_out.write_text(json.dumps(r, indent=1))
        console.print(f"wrote {json_out}")


@app.command()
def acoustics(split: str = typer.Option("val", "--split", help="Split whose homes are measured."),
              preset: str = typer.Option("cpu", "--preset", help="Scene preset."),
              homes: int = typer.Option(None, "--homes", help="Only the first N homes of the split.")) -> None:
    """Reverberation per room type: Schroeder T60 per octave band, one impulse response per room."""
    from savibench.bench.reverb import run_reverb_survey
    from savibench.sim.materials import OCTAVE_BANDS

    _single_thread()
    with console.status(f"measuring every room of the {preset} {split} homes"):
        r = run_reverb_survey(split=split, preset=preset, limit=homes)
    table = Table("room type", "rooms", "T60 mid median (s)", "mid p90 (s)", "4 kHz / mid",
                  *(f"{band} Hz" if band < 1000 else f"{band // 1000} kHz" for band in OCTAVE_BANDS),
                  title=f"Schroeder T20 x 3 per octave band, {r['homes']} {preset} {split} homes "
                  "(mid = mean of 500 Hz and 1 kHz)")
    rows = list(r["by_type"].items()) + ([("living + bedrooms", r["living_and_bedrooms"])]
                                         if r["living_and_bedrooms"] else [])
    for kind, figures in rows:
        table.add_row(kind, str(figures["rooms"]), f"{figures['mid_median']:.2f}", f"{figures['mid_p90']:.2f}",
                      f"{figures['ratio_4k']:.2f}", *(f"{value:.2f}" for value in figures["bands"]))
    console.print(table)
    livelier, total = r["bathrooms_livelier"]
    console.print(f"bathrooms livelier than their home's median room: {livelier} of {total}")
