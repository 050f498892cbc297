"""Figures from results files (matplotlib, headless): success against silence, and one episode's path.

``plot_silence`` draws the paper's Fig. 5: for each agent, the cumulative success rate against the
silence ratio (n* / sound duration in steps); a point (x, y) means a fraction y of *all* episodes
succeeded and had a ratio up to x, so every curve ends at the agent's overall success rate. Right of
x = 1 no agent can arrive while the goal still sounds. ``plot_trajectory`` replays one episode's
actions and draws its path on the top-down map with the start pose, the goal, its view points and
where the sound stopped.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402

from savibench.envs.runtime import TaskRuntime  # noqa: E402
from savibench.errors import SavibenchError  # noqa: E402
from savibench.figures import agent_color, draw_scene_map, save_figure  # noqa: E402
from savibench.leaderboard import budget_amount, replay_path, results_label, results_runtime  # noqa: E402
from savibench.results import load_results  # noqa: E402
from savibench.sim.acoustics import acoustics_recorded, versions_text  # noqa: E402
from savibench.sim.types import HEADING_VECTORS  # noqa: E402


def cumulative_success(records: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Sorted silence ratios x and y(x) = successful episodes with ratio ≤ x over all episodes (fractions)."""
    if not records:
        raise SavibenchError("no episodes to plot; the results file holds none.")
    ratios = np.array([r["silence_ratio"] for r in records], dtype=float)
    success = np.array([r["success"] for r in records], dtype=float)
    order = np.argsort(ratios, kind="stable")
    return ratios[order], np.cumsum(success[order]) / len(records)


def _agent_label(results: dict, with_task: bool) -> str:
    label = f"{results_label(results)} {results['agent']['version']}"  # e.g. 'savi/oracle-descriptor 1.0'
    if with_task:
        label += f" ({results['task']})"
    label += f": {results['aggregate']['success']['mean']:.1%} of {len(results['episodes'])}"
    trained = _trained_on(results.get("budget") or {})
    return f"{label} ({trained})" if trained else label


def _trained_on(budget: dict) -> str:
    """What a results file's agent was trained on, for a legend: '2.00M steps, seed 0' ('' if untrained)."""
    amount = budget_amount(budget)
    if not amount or amount == "0 steps":
        return ""
    return f"{amount}, seed {budget['training_seed']}" if budget.get("training_seed") is not None else amount


def results_setup(runs: list[dict]) -> str:
    """The preset, split, homes and acoustics of results files: 'cpu preset, test split, homes g4, acoustics a2'
    ('?' for what none records, acoustics a1 where a file records none)."""
    simulators = [run.get("simulator") or {} for run in runs]

    def joined(values) -> str:
        return "/".join(sorted({str(v) for v in values if v is not None})) or "?"

    return (f"{joined(r.get('preset') for r in runs)} preset, {joined(r.get('split') for r in runs)} split, "
            + versions_text(joined(s.get("generator_version") for s in simulators),
                            joined(acoustics_recorded(s) for s in simulators)))


def plot_silence(results_files: list[Path], out: Path) -> Path:
    """Write the cumulative success vs silence ratio figure, one curve per results file; returns ``out``."""
    if not results_files:
        raise SavibenchError("plot silence needs at least one results file (--results FILE).")
    runs = [load_results(path) for path in results_files]
    curves = [cumulative_success(results["episodes"]) for results in runs]
    tasks = sorted({results["task"] for results in runs})
    right = _right_edge(runs, curves)
    fig, ax = plt.subplots(figsize=(7, 4.5 + 0.16 * (len(runs) + 1)), dpi=150)
    labels = [_agent_label(results, with_task=len(tasks) > 1) for results in runs]
    for index, (x, y) in enumerate(curves):
        twin = _first_equal_curve(curves[:index], (x, y))
        label, style = labels[index], "-"
        if twin is not None:  # drawn dashed on top of its twin, which it would otherwise hide
            label, style = f"{label}; same curve as {results_label(runs[twin])}", (0, (4, 3))
        ax.step(np.r_[0.0, x, right], np.r_[0.0, y, y[-1]] * 100, where="post", label=label, linestyle=style,
                color=agent_color(results_label(runs[index])))
    ax.axvline(1.0, color="black", linestyle=":", linewidth=1,
               label="x > 1: the sound ends before the shortest path arrives")  # in the legend: no text on curves
    ax.set_xlim(0, right)
    top = max(float(y[-1]) for _, y in curves) * 100
    ax.set_ylim(bottom=-0.03 * max(top, 1.0))  # a curve near 0 % stays visible above the axis
    ax.set_xlabel("silence ratio x = n* / sound duration (both in steps)")
    ax.set_ylabel("cumulative success (% of all episodes)")
    ax.set_title(f"Cumulative success vs silence ratio on {', '.join(tasks)} ({results_setup(runs)})\n"
                 "y = % of all episodes that succeeded with silence ratio ≤ x", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.13), frameon=False)  # below: hides no curve
    ax.grid(alpha=0.3)
    return save_figure(fig, out)


def _right_edge(runs: list[dict], curves: list[tuple[np.ndarray, np.ndarray]]) -> float:
    """The x axis's end: a little beyond the largest silence ratio of a success (every curve is flat after its
    last), at least 2 and at most the largest ratio of all."""
    successes = [float(r["silence_ratio"]) for results in runs for r in results["episodes"] if r["success"]]
    largest = max(float(x[-1]) for x, _ in curves)
    return min(largest, max(2.0, max(successes, default=0.0) * 1.15)) * 1.02


def _first_equal_curve(earlier: list[tuple[np.ndarray, np.ndarray]], curve: tuple[np.ndarray, np.ndarray]
                       ) -> int | None:
    """The index of the first of ``earlier`` curves equal to ``curve`` (same points), or None."""
    for index, (x, y) in enumerate(earlier):
        if np.array_equal(x, curve[0]) and np.array_equal(y, curve[1]):
            return index
    return None


def _record(results: dict, episode_id: str, source: Path) -> dict:
    for record in results["episodes"]:
        if record["episode_id"] == episode_id:
            return record
    ids = [r["episode_id"] for r in results["episodes"][:3]]
    raise SavibenchError(f"episode {episode_id!r} is not in {source}; its ids look like {', '.join(ids)}.")


def plot_trajectory(results_file: Path, episode_id: str, out: Path, runtime: TaskRuntime | None = None) -> Path:
    """Write the top-down map of one episode's replayed path; returns ``out``.

    Shows the start (marker and heading arrow), the path, where the sound stopped (the pose at step
    == duration, when the episode lasted that long), the end, the goal object and its view points.
    ``runtime`` defaults to the results file's task, split and dataset.
    """
    results = load_results(results_file)
    record = _record(results, episode_id, Path(results_file))
    runtime = runtime or results_runtime(results)
    episode = runtime.episode(episode_id)
    scene, poses = replay_path(runtime, episode_id, record["actions"])
    xy = scene.node_positions[[node for node, _ in poses], :2]
    width = max(r.bounds[2] for r in scene.rooms)
    height = max(r.bounds[3] for r in scene.rooms)
    fig, ax = plt.subplots(figsize=(max(7.0, width * 0.45 + 3), max(4.5, height * 0.45)), dpi=150)
    labels = draw_scene_map(scene, ax, graph=False)
    steps = LineCollection(np.stack([xy[:-1], xy[1:]], axis=1), cmap="viridis", linewidths=2.0, zorder=6,
                           label=f"path ({len(poses) - 1} actions)")
    steps.set_array(np.arange(len(poses) - 1))
    ax.add_collection(steps)
    fig.colorbar(steps, ax=ax, shrink=0.5, pad=0.01, label="step")
    view_points = scene.node_positions[list(episode.view_points), :2]
    ax.scatter(view_points[:, 0], view_points[:, 1], s=60, marker="s", facecolors="none", edgecolors="tab:green",
               linewidths=1.4, zorder=7, label="goal view points")
    ax.scatter(*episode.goal_position[:2], s=260, marker="*", color="gold", edgecolors="black", zorder=8,
               label=f"goal: {episode.object_category} (object {episode.object_id})")
    _draw_start(ax, xy[0], poses[0][1])
    if len(poses) - 1 >= episode.duration:
        # Above the end marker and smaller, so that it shows where the agent stops where the sound did.
        ax.scatter(*xy[episode.duration], s=55, marker="v", color="tab:purple", edgecolors="black", zorder=10,
                   label=f"sound stopped (step {episode.duration})")
    ended = "STOP" if record["actions"][-1] == 0 else "truncated"
    ax.scatter(*xy[-1], s=90, marker="X", color="tab:red", edgecolors="black", zorder=9, label=f"end ({ended})")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)
    outcome = "success" if record["success"] else "failure"
    ax.set_title(f"{results['agent']['name']} on {results['task']}, episode {episode_id}: {outcome}\n"
                 f"SPL {record['spl']:.2f}, DTG {record['dtg']:.1f} m, sound {episode.duration} steps (1 s each), "
                 f"n* {episode.num_action}; {results_setup([results])}", fontsize=9)
    return save_figure(fig, out, labels=labels)


def _draw_start(ax, start: np.ndarray, heading: int) -> None:
    ax.scatter(*start, s=90, marker="o", color="tab:orange", edgecolors="black", zorder=9, label="start")
    dx, dy, _ = HEADING_VECTORS[heading] * 0.8
    ax.annotate("", xy=(start[0] + dx, start[1] + dy), xytext=tuple(start), zorder=9,
                arrowprops={"arrowstyle": "-|>", "color": "tab:orange", "linewidth": 2})
