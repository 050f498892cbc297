"""Every results file committed under ``runs/`` (training seeds, longer runs, diagnostics, ablated
observations), so that a table's entry can be read beside its other seeds and budgets.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

from savibench.leaderboard import budget_text, format_metric, results_label
from savibench.report.navigation import markdown_table
from savibench.report.sources import DEFAULT_ACOUSTICS, NAVIGATION_TASKS, Sources
from savibench.sim.presets import GENERATOR_VERSION

COLUMNS = ("Results file", "Agent", "Success", "SPL", "DTG (m)", "Budget", "Seeds", "Made on", "Notes")


def _row(sources: Sources, path: Path, results: dict) -> list[str]:
    simulator = results["simulator"]
    seed = results["budget"].get("training_seed")
    notes = []
    if results.get("ablated_observations"):
        notes.append("observations zeroed: " + ", ".join(results["ablated_observations"]))
    keys = [k for k in results["privileged_keys"] if not (results["perfect_stopping"] and k == "on_view_point")]
    if keys:
        notes.append("privileged: " + ", ".join(keys))
    return [f"`{path.relative_to(sources.root).as_posix()}`", f"{results_label(results)} {results['agent']['version']}",
            *(format_metric(m, results["aggregate"][m]) for m in ("success", "spl", "dtg")), budget_text(results),
            (f"train {seed}, " if seed is not None else "") + f"eval {results['seed']}",
            f"{results['preset']}, {simulator.get('generator_version') or 'not recorded'}, "
            f"{simulator.get('acoustics_version') or DEFAULT_ACOUSTICS}", "; ".join(notes)]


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


def runs_section(sources: Sources) -> list[str]:
    """The table of every committed run's results files, by task, and which training seeds they cover."""
    paths = sorted(p for p in sources.runs().rglob("results*.json")) if sources.runs().is_dir() else []
    found = [(path, sources.run_results(path)) for path in paths]
    found = [(path, results) for path, results in found if results["task"] in NAVIGATION_TASKS]
    lines = ["## Results files of the committed runs", ""]
    if not found:
        return [*lines, "None: no results file is committed under `runs/`.", ""]
    entries = [sources.results(e) for task in NAVIGATION_TASKS for e in sources.entries(task)]
    lines += ["Results files kept beside the training runs in `runs/` (other training seeds, longer runs, "
              "diagnostics, ablated observations); not leaderboard entries, but replayed like them when made on the "
              f"current homes ({GENERATOR_VERSION}). Success and SPL in %, DTG in metres, 95 % scene-clustered "
              "intervals.", ""]
    for title, current in ((f"On the current homes ({GENERATOR_VERSION})", True),
                           ("On older homes (not comparable with the rows above)", False)):
        rows = [_row(sources, path, results) for path, results in found
                if (results["simulator"].get("generator_version") == GENERATOR_VERSION) == current]
        lines += [f"### {title}", "", *(markdown_table(COLUMNS, rows) if rows else ["None."]), ""]
    return [*lines, "Training seeds with a results file (entries and runs together):", "",
            *_seeds(entries + [results for _, results in found]), ""]
