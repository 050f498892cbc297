"""The report's figures and diagnostics: Fig. 5 (success against silence), the goal descriptor's accuracy,
and the per-goal x distractor success matrix, each beside the paper's figures.

A section returns its markdown lines and the figures it needs; figures are drawn only when the report is
written (``--check`` compares the markdown alone).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from savibench.leaderboard import entry_label
from savibench.paper import DESCRIPTOR_ACCURACY, DISTRACTOR_MATRIX
from savibench.report.navigation import METHODS, markdown_table
from savibench.report.sources import NAVIGATION_TASKS, Sources, entry_ablation, is_current
from savibench.sim.acoustics import UNRECORDED_ACOUSTICS, versions_text
from savibench.sim.presets import GENERATOR_VERSION


@dataclass(frozen=True)
class Figure:
    """A PNG the report links to: its file name under ``figures/`` and how to draw it there."""

    name: str
    draw: Callable[[Path], Path]


def _method_order(entry: dict) -> tuple[int, str]:
    labels = [m.label for m in METHODS]
    label = entry_label(entry)
    return (labels.index(label) if label in labels else len(labels), label)


def _silence_rows(sources: Sources, entries: list[dict]) -> list[list[str]]:
    rows = []
    for entry in entries:
        records = sources.results(entry)["episodes"]
        silent = [r for r in records if r["silence_ratio"] > 1.0]
        late = sum(r["success"] for r in silent)
        rows.append([entry_label(entry), f"{len(silent) / len(records):.1%}",
                     f"{sum(r['success'] for r in records) / len(records):.1%}", f"{late / len(records):.1%}"])
    return rows


def _drawn_in_silence_figure(entry: dict) -> bool:
    """False for an agent told the goal (the oracle, the planner diagnostics); a SAVi ablation told it (the oracle
    descriptor) is drawn."""
    told = {"goal_vector", "oracle_action"} & set(entry.get("privileged_keys") or ())
    return not told or entry_ablation(entry) is not None


def silence_section(sources: Sources) -> tuple[list[str], list[Figure]]:
    """Fig. 5 for every task: all agents' cumulative success against the silence ratio on one plot."""
    from savibench.plots import plot_silence, results_setup

    lines = ["## Fig. 5: cumulative success against the silence ratio", "",
             "A point (x, y) means a share y of *all* episodes succeeded and had a silence ratio (n* over the sound's "
             "duration in steps) of at most x; right of x = 1 no agent can arrive while the goal still sounds. The "
             "paper draws unheard sounds. Agents told the goal are not drawn: the oracle reaches every goal, so its "
             "curve is just the distribution of the ratios and would flatten the others, and the planner diagnostics' "
             "rows are in the tables only (SAVi's oracle-descriptor ablation is drawn); entries made on older homes "
             "are not drawn.", ""]
    figures = []
    for task in NAVIGATION_TASKS:
        entries = sorted((e for e in sources.entries(task) if is_current(e) and e["agent"] != "oracle"),
                         key=_method_order)
        lines += [f"### {task.capitalize()}", ""]
        if not entries:
            lines += [f"No entry on homes {GENERATOR_VERSION} to draw.", ""]
            continue
        runs = [sources.results(e) for e in entries]
        counts = "/".join(str(n) for n in sorted({len(r["episodes"]) for r in runs}))
        lines += [f"{counts} episodes per entry ({results_setup(runs)}).", ""]
        paths = [sources.results_path(e) for e in entries if _drawn_in_silence_figure(e)]
        name = f"silence_{task}.png"
        if paths:
            figures.append(Figure(name, lambda out, paths=paths: plot_silence(paths, out)))
            lines += [f"![cumulative success against the silence ratio, {task}](figures/{name})", ""]
        lines += [*markdown_table(("Entry", "episodes with ratio > 1", "Success", "successes with ratio > 1 "
                                   "(share of all episodes)"), _silence_rows(sources, entries)), ""]
    return lines, figures


# --- goal descriptor ----------------------------------------------------------------------------
_HOMES = re.compile(r"-(g\d+)(a\d+)?(?:-|$)")


def _versions_in_name(path: str | Path) -> tuple[str, str | None] | None:
    """(homes, acoustics or None) that a run folder's name gives ('-g4a2-', '-g3-'), the last part that names them."""
    found = [m for part in Path(path).parts if (m := _HOMES.search(part))]
    return (found[-1].group(1), found[-1].group(2)) if found else None


def homes_of(path: str | Path, record: dict | None = None) -> str:
    """The homes' generator a run or bench file ``record`` names (``simulator.generator_version``), else the one in
    its folder's name (``descriptor-category-g3-cpu-s0``, ``gan-unheard-cpu-g4a2-s0``; older files), else
    'not recorded'."""
    recorded = ((record or {}).get("simulator") or {}).get("generator_version")
    named = _versions_in_name(path)
    return recorded or (named[0] if named else "not recorded")


def made_on(path: str | Path, record: dict | None = None) -> str:
    """'homes g4, acoustics a2': the versions a run or bench file records, else those its folder's name gives; homes
    known without an acoustics version predate them (acoustics a1, as for entries without the field)."""
    homes = homes_of(path, record)
    acoustics = ((record or {}).get("simulator") or {}).get("acoustics_version")
    if acoustics is None:
        named = _versions_in_name(path)
        acoustics = (named[1] if named and named[1] else
                     UNRECORDED_ACOUSTICS if homes != "not recorded" else "not recorded")
    return versions_text(homes, acoustics)


def _best_epoch(metrics_file: Path) -> dict | None:
    lines = [json.loads(line) for line in metrics_file.read_text().splitlines() if line.strip()]
    if not lines:
        return None
    return next((r for r in lines if r["epoch"] == lines[-1]["best_epoch"]), lines[-1])


def _offline_row(sources: Sources, run: Path, config: dict) -> list[str] | None:
    best = _best_epoch(run / "metrics.jsonl") if (run / "metrics.jsonl").is_file() else None
    if best is None:
        return None
    objective, baseline = config["objective"], config.get("baseline", {})
    if objective.startswith("location"):
        score = f"{best['val_error_m']:.2f} m"
        against = f"{baseline['mean_error_m']:.2f} m (train mean)" if "mean_error_m" in baseline else "-"
    else:
        score = f"{best['val_accuracy']:.1%}"
        against = f"{baseline['majority_accuracy']:.1%} (majority)" if "majority_accuracy" in baseline else "-"
    train, val = config["config"]["train"], config["config"]["val"]
    return [f"`{run.relative_to(sources.root).as_posix()}`", objective, made_on(run, config),
            f"{train['pairs']:,} / {val['pairs']:,}", f"{best['epoch']} of {config['config']['epochs']}", score,
            against]


def _offline_runs(sources: Sources) -> list[tuple[Path, dict]]:
    """The runs of ``savibench data train`` (a descriptor module's objective) under ``runs/``, with their run.json."""
    from savibench.train.supervised import OBJECTIVES

    runs = []
    for path in sorted(sources.runs().rglob("run.json")):
        config = json.loads(path.read_text())
        if config.get("objective") in OBJECTIVES:
            runs.append((path.parent, config))
    return runs


def _bench_files(sources: Sources) -> list[tuple[Path, dict]]:
    benches = []
    for path in sorted(sources.runs().rglob("bench-*.json")):
        result = json.loads(path.read_text())
        if isinstance(result, dict) and {"per_step", "aggregated", "by_distance"} <= set(result):
            benches.append((path, result))
    return benches


def _bench_rows(sources: Sources, path: Path, result: dict) -> list[list[str]]:
    where = f"`{path.relative_to(sources.root).as_posix()}`"
    walked = f"{result['task']} {result['split']}, {result['episodes']} episodes by {result['walker']}"
    homes = made_on(result["location_checkpoint"], result)
    old_baseline = " (not aggregated)" if not result.get("aggregated_baseline") else ""
    return [[where if kind == "per_step" else "", homes, walked if kind == "per_step" else "", label,
             f"{result[kind]['steps']:,}", f"{result[kind]['location_error_m']:.2f}",
             f"{result[kind]['baseline_error_m']:.2f}" + (old_baseline if kind == "aggregated" else ""),
             f"{result[kind]['category_accuracy']:.1%}"]
            for kind, label in (("per_step", "without (per sounding step)"), ("aggregated", "with f_λ"))]


def _missing_bench(offline: list[tuple[Path, dict]], sources: Sources) -> str:
    current = {c["objective"]: run for run, c in offline if homes_of(run, c) == GENERATOR_VERSION}
    if set(current) != {"location", "category"}:
        return (f"No `savibench bench descriptor` output made on homes {GENERATOR_VERSION} is committed, nor both "
                f"predictors trained on them; train them with `savibench data train`, then run the command below.")
    location, category = (current[k].relative_to(sources.root.parent).as_posix() for k in ("location", "category"))
    folder = f"leaderboards/runs/descriptor-bench-{GENERATOR_VERSION}-cpu"
    return (f"No `savibench bench descriptor` output made on homes {GENERATOR_VERSION} is committed. To add it, run "
            f"`savibench bench descriptor --location {location}/best.pt --category {category}/best.pt --episodes 200 "
            f"--json {folder}/bench-unheard-test.json --out {folder}/bench-unheard-test.png` and commit both files.")


def descriptor_section(sources: Sources) -> tuple[list[str], list[Figure]]:
    """The descriptor's offline accuracy, its accuracy as an agent walks (with / without f_λ) and the figure."""
    offline = _offline_runs(sources)
    rows = [row for run, config in offline if (row := _offline_row(sources, run, config))]
    lines = ["## Goal descriptor accuracy", "",
             "Offline: the location and category predictors trained on `savibench data audio` pairs "
             "(`savibench data train`), scored on the val split's pairs at their best epoch. The homes' version is "
             "the one the run file records, else (older runs) the one in the run folder's name (a name without an "
             "acoustics version predates them: acoustics a1).", "",
             *markdown_table(("Run", "Module", "Made on", "Train / val pairs", "Best epoch", "Val score", "Baseline"),
                             rows), ""]
    benches = _bench_files(sources)
    lines += ["As an agent walks test episodes (`savibench bench descriptor`): location error and category "
              "accuracy per sounding step (the paper's 'without aggregation') and of f_λ's estimate on every step "
              "after the first sound ('with aggregation'), against a baseline that ignores the sound and predicts the "
              "train pairs' mean offset ((0, 0) up to noise, as their headings are uniform), on the same steps and, "
              "for 'with f_λ', aggregated by the same f_λ (older files compared it with the per-step baseline: "
              "'not aggregated'). "
              f"*Paper* rows: {DESCRIPTOR_ACCURACY.source}. The two are not like for like: the paper's are SAVi's "
              "own descriptor (its location predictor trained on its rollouts) as SAVi walks Matterport3D, ours the "
              "offline predictors (each row's run) as the walker named walks our homes, and our 'with f_λ' rows "
              "count the silent steps too (the paper does not say over which steps it averages), so whether "
              "aggregation lowers the error is not the same test in both.",
              ""]
    table = [row for path, result in benches for row in _bench_rows(sources, path, result)]
    table += [["*paper*", "Matterport3D", "", f"*{name}*", "", f"*{values[0]:.1f}*", "", f"*{values[1]:.1f} %*"]
              for name, values in DESCRIPTOR_ACCURACY.rows.items()]
    lines += [*markdown_table(("Measured by", "Made on", "Walked", "Aggregation", "Steps", "Location error (m)",
                               "Baseline (m)", "Category accuracy"), table), ""]
    current = [(path, result) for path, result in benches
               if homes_of(result["location_checkpoint"], result) == GENERATOR_VERSION]
    if not current:
        lines += [_missing_bench(offline, sources), ""]
    lines += [_aggregation_outcome(sources, path, result) for path, result in current] + ([""] if current else [])
    figures = []
    for path, result in benches:
        homes = homes_of(result["location_checkpoint"], result)
        name = f"descriptor_{homes}_{result['task']}_{result['split']}.png"
        figures.append(Figure(name, lambda out, result=result: _plot_descriptor(result, out)))
        where = path.relative_to(sources.root).as_posix()
        lines += [f"![goal descriptor against distance, {where}](figures/{name})", "",
                  f"*Location error and category accuracy against the geodesic distance to the goal, "
                  f"{made_on(result['location_checkpoint'], result)}, from `{where}`.*", ""]
    return lines, figures


def _aggregation_outcome(sources: Sources, path: Path, result: dict) -> str:
    """What aggregation did in one walk of the current homes, against the paper's claim that it helps both."""
    before, after = result["per_step"], result["aggregated"]
    paper = DESCRIPTOR_ACCURACY.rows

    def moved(key: str, lower_is_better: bool) -> str:
        better = (after[key] < before[key]) == lower_is_better
        return "better" if better and after[key] != before[key] else "not better"

    location, category = moved("location_error_m", True), moved("category_accuracy", False)
    return (f"- `{path.relative_to(sources.root).as_posix()}` ({result['task']}): with f_λ the category is "
            f"{category} ({before['category_accuracy']:.1%} → {after['category_accuracy']:.1%}; paper, unheard: "
            f"{paper['without aggregation'][1]} → {paper['with aggregation'][1]} %) and the location is {location} "
            f"({before['location_error_m']:.2f} → {after['location_error_m']:.2f} m; paper: "
            f"{paper['without aggregation'][0]} → {paper['with aggregation'][0]} m), its sound-blind baseline going "
            f"{before['baseline_error_m']:.2f} → {after['baseline_error_m']:.2f} m over the same steps.")


def _plot_descriptor(result: dict, out: Path) -> Path:
    from savibench.bench.descriptor import plot_descriptor

    return plot_descriptor(result, out, made_on(result["location_checkpoint"], result))


# --- per-goal x distractor matrix -------------------------------------------------------------
def _paper_matrix() -> list[str]:
    rows = [[goal, *(f"{v:.2f}" for v in values)] for goal, values in DISTRACTOR_MATRIX.rows.items()]
    return [f"*Paper* ({DISTRACTOR_MATRIX.source}; SAVi):", "",
            *markdown_table(("Goal", *DISTRACTOR_MATRIX.columns), rows), ""]


PAPER_GOALS = {"Chair": "chair", "Cabinet": "cabinet", "Counter": "counter", "Sink": "sink", "TV": "tv_monitor"}


def _paper_goals(categories: list[str], types: list[str], table: np.ndarray) -> list[str]:
    """Our rows for the paper's five goals: mean success over the distractor types and the hardest type."""
    rows = []
    for paper_name, category in PAPER_GOALS.items():
        if category not in categories:
            rows.append([paper_name, "no episodes", "", ""])
            continue
        values = table[categories.index(category)]
        hardest = int(np.nanargmin(values))
        rows.append([paper_name, f"{np.nanmean(values):.2f}", f"{types[hardest]} ({values[hardest]:.2f})",
                     f"{int(np.isfinite(values).sum())}"])
    return markdown_table(("Goal", "mean over distractor types", "hardest type", "types"), rows)


def _plot_matrix(title: str, categories: list[str], types: list[str], table: np.ndarray, out: Path) -> Path:
    import matplotlib.pyplot as plt

    from savibench.figures import save_figure

    fig, ax = plt.subplots(figsize=(max(6.0, 0.45 * len(types) + 3), max(4.0, 0.35 * len(categories) + 2)), dpi=150)
    image = ax.imshow(np.ma.masked_invalid(table), cmap="viridis", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(types)), types, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(categories)), [c.replace("_", " ") for c in categories], fontsize=7)
    for (row, column), value in np.ndenumerate(table):
        if np.isfinite(value):
            ax.text(column, row, f"{value:.2f}", ha="center", va="center", fontsize=5,
                    color="white" if value < 0.5 else "black")
    ax.set_xlabel("distractor sound")
    ax.set_ylabel("goal category")
    ax.set_title(title, fontsize=9)
    fig.colorbar(image, ax=ax, label="success rate")
    return save_figure(fig, out)


def _matrix_results(sources: Sources) -> list[tuple[str, str, dict]]:
    """(figure stem, where it comes from, results) of every current-homes ``matrix`` results file: the board's
    entries, then any committed under ``runs/``."""
    found = [(entry_label(e), f"entry {entry_label(e)} {e['agent_version']}", sources.results(e))
             for e in sorted(sources.entries("matrix"), key=_method_order) if is_current(e)]
    paths = sorted(sources.runs().rglob("results*.json")) if sources.runs().is_dir() else []
    for path in paths:
        results = sources.run_results(path)
        if results["task"] == "matrix" and results["simulator"].get("generator_version") == GENERATOR_VERSION:
            where = path.relative_to(sources.root).as_posix()
            found.append((where.removesuffix(".json").replace("/", "_"), f"`{where}`", results))
    return found


def matrix_section(sources: Sources) -> tuple[list[str], list[Figure]]:
    """The ``matrix`` task's success per goal category x distractor type as heatmaps, beside the paper's table."""
    from savibench.matrix import success_matrix

    lines = ["## Success per goal category and distractor type", ""]
    found = _matrix_results(sources)
    if not found:
        lines += [f"Missing: no results file of the `matrix` task made on homes {GENERATOR_VERSION} is committed (no "
                  "entry in `leaderboards/matrix.json`, none under `runs/`). Make one with `savibench eval --task "
                  "matrix --agent AGENT` and `savibench leaderboard submit` it. The paper's matrix is SAVi's, which "
                  "needs SAVi's distractor weights (`runs/savi-distractor-*`; the training table says how far it "
                  "got).", ""]
    figures = []
    for stem, where, results in found:
        categories, types, table = success_matrix(results)
        name = f"matrix_{stem}.png"
        title = (f"{results['agent']['name']} {results['agent']['version']}: success per goal x distractor "
                 f"({len(results['episodes'])} episodes, homes {GENERATOR_VERSION})")
        figures.append(Figure(name, lambda out, args=(title, categories, types, table): _plot_matrix(*args, out)))
        lines += [f"![{title}](figures/{name})", "", f"*From {where}.* Our rows for the paper's five goals:", "",
                  *_paper_goals(categories, types, table), ""]
    return lines + _paper_matrix(), figures
