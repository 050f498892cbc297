"""Every results file committed under ``runs/`` (training seeds, longer runs, diagnostics, ablated
observations), so that a table's entry can be read beside its other seeds and budgets.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from savibench.leaderboard import budget_amount, budget_text, format_metric, results_label
from savibench.report.navigation import markdown_table
from savibench.report.sources import NAVIGATION_TASKS, Sources
from savibench.sim.acoustics import acoustics_recorded
from savibench.sim.presets import GENERATOR_VERSION

COLUMNS = ("Results file", "Agent", "Success", "SPL", "DTG (m)", "Budget", "Seeds", "Made on", "Notes")


def _made_on_cell(results: dict) -> str:
    """'cpu, g4, a2': the preset, homes and acoustics a results file was made on (acoustics a1 where unrecorded)."""
    simulator = results["simulator"]
    return (f"{results['preset']}, {simulator.get('generator_version') or 'not recorded'}, "
            f"{acoustics_recorded(simulator)}")


def _fingerprint(results: dict) -> str:
    """What makes two results files the same measurement: agent, version, task, seeds and metrics."""
    import json

    return json.dumps([results_label(results), results["agent"]["version"], results["task"], results["seed"],
                       results["budget"].get("training_seed"), results["aggregate"]], sort_keys=True)


def _row(sources: Sources, path: Path, results: dict, on_boards: set[str]) -> list[str]:
    seed = results["budget"].get("training_seed")
    notes = ["the board's entry" if _fingerprint(results) in on_boards else "",
             "the shipped float16 weights" if results["agent"].get("checkpoint_shipped") else ""]
    if results.get("ablated_observations"):
        notes.append("observations zeroed: " + ", ".join(results["ablated_observations"]))
    keys = [k for k in results["privileged_keys"] if not (results["perfect_stopping"] and k == "on_view_point")]
    if keys:
        notes.append("privileged: " + ", ".join(keys))
    return [f"`{path.relative_to(sources.root).as_posix()}`", f"{results_label(results)} {results['agent']['version']}",
            *(format_metric(m, results["aggregate"][m]) for m in ("success", "spl", "dtg")), budget_text(results),
            (f"train {seed}, " if seed is not None else "") + f"eval {results['seed']}", _made_on_cell(results),
            "; ".join(note for note in notes if note)]


def _seeds(found: list[dict]) -> list[str]:
    """Per (agent, task, homes): the training seeds with a plain (not ablated) results file."""
    seeds: dict[tuple[str, str, str], set[str]] = defaultdict(set)
    for results in found:
        if results.get("ablated_observations") or results["budget"].get("training_steps") is None:
            continue
        seed = results["budget"].get("training_seed")
        homes = results["simulator"].get("generator_version") or "not recorded"
        seeds[results_label(results), results["task"], homes].add("not recorded" if seed is None else str(seed))
    return [f"- {agent} on {task}, homes {homes}: training seed{'s' if len(s) > 1 else ''} {', '.join(sorted(s))}"
            for (agent, task, homes), s in sorted(seeds.items())]


SEED_COLUMNS = ("Agent", "Task", "Made on", "Budget", "Training seeds", "Success per seed", "Success over seeds",
                "SPL per seed", "SPL over seeds")


def _seed_table(found: list[dict]) -> list[str]:
    """Per (agent, task, preset, homes, acoustics, budget, episodes) trained with two or more seeds: each seed's
    Success and SPL and their mean and standard deviation over the seeds (one results file a seed, the first
    found)."""
    groups: dict[tuple, dict[int, dict]] = defaultdict(dict)
    for results in found:
        seed = results["budget"].get("training_seed")
        if results.get("ablated_observations") or seed is None:
            continue
        key = (results_label(results), results["task"], _made_on_cell(results), budget_amount(results["budget"]),
               len(results["episodes"]))
        groups[key].setdefault(seed, results)
    rows = []
    for (label, task, made_on, amount, _), by_seed in sorted(groups.items()):
        if len(by_seed) < 2:
            continue
        seeds = sorted(by_seed)
        cells = []
        for metric in ("success", "spl"):
            values = 100.0 * np.array([by_seed[seed]["aggregate"][metric]["mean"] for seed in seeds])
            cells += [" / ".join(f"{v:.1f}" for v in values), f"{values.mean():.1f} (sd {values.std(ddof=1):.1f})"]
        rows.append([label, task, made_on, amount, ", ".join(map(str, seeds)), *cells])
    if not rows:
        return []
    return ["Agents trained with several seeds on the same budget (entries and runs together): each seed's "
            "Success and SPL (%) on the same test episodes, and their mean with the standard deviation over the "
            "seeds (between-seed spread; each seed's own 95 % interval is in its row above or on the board).", "",
            *markdown_table(SEED_COLUMNS, rows), ""]


def runs_section(sources: Sources) -> list[str]:
    """The table of every committed run's results files, by task, and which training seeds they cover."""
    paths = sorted(p for p in sources.runs().rglob("results*.json")) if sources.runs().is_dir() else []
    found = [(path, sources.run_results(path)) for path in paths]
    found = [(path, results) for path, results in found if results["task"] in NAVIGATION_TASKS]
    lines = ["## Results files of the committed runs", ""]
    if not found:
        return [*lines, "None: no results file is committed under `runs/`.", ""]
    entries = [sources.results(e) for task in NAVIGATION_TASKS for e in sources.entries(task)]
    on_boards = {_fingerprint(results) for results in entries}
    lines += ["Results files kept beside the training runs in `runs/`: the files the boards' entries were submitted "
              "from (Notes: the board's entry; the same numbers as Tables 1-3), and those of other training seeds, "
              "longer runs, diagnostics and ablated observations, which are not entries but are replayed like them "
              f"when made on the current homes ({GENERATOR_VERSION}). Success and SPL in %, DTG in metres, 95 % "
              "scene-clustered intervals.", ""]
    for title, current in ((f"On the current homes ({GENERATOR_VERSION})", True),
                           ("On older homes (not comparable with the rows above)", False)):
        rows = [_row(sources, path, results, on_boards) for path, results in found
                if (results["simulator"].get("generator_version") == GENERATOR_VERSION) == current]
        lines += [f"### {title}", "", *(markdown_table(COLUMNS, rows) if rows else ["None."]), ""]
    every = entries + [results for _, results in found]
    return [*lines, *_seed_table(every), "Training seeds with a results file (entries and runs together):", "",
            *_seeds(every), ""]
