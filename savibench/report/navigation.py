"""The paper's navigation tables (Tables 1-3) with savibench's entries beside its numbers, and the entries
that belong in none of them (made on older homes, or diagnostics).

Each method is a row of ours (mean and 95 % scene-clustered interval, budget, seeds, the homes and acoustics
it was made on, verified or replayed) with the paper's row under it in italics. A method without an entry
on the current homes is a "not yet" row; an entry made on older homes is never put beside current ones but
listed in its own table.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from savibench.leaderboard import METRIC_LABELS, budget_text, entry_label, format_metric
from savibench.metrics import METRICS
from savibench.paper import (
    ORACLE_DESCRIPTOR_HEARD_SPL,
    PAPER_DIFFERENCES,
    TABLE1_HEARD,
    TABLE1_UNHEARD,
    TABLE2_DISTRACTOR,
    TABLE3_ABLATIONS,
    PaperTable,
)
from savibench.report.sources import NAVIGATION_TASKS, Sources, homes_of, is_current
from savibench.sim.acoustics import ACOUSTICS_VERSION, acoustics_recorded, versions_text
from savibench.sim.presets import GENERATOR_VERSION


@dataclass(frozen=True)
class Method:
    """A row of the paper's tables and the savibench entry that fills it."""

    title: str
    """How the row is named in the report."""
    label: str
    """The leaderboard entry label (agent, '+perfect-stopping' where the paper's method has it)."""
    paper: str | None = None
    """The row's name in the paper's tables (None: the paper has no such row)."""
    ablation: str | None = None
    """SAVi's ablation this row evaluates (None: the agent itself)."""


ORACLE = Method("Oracle (privileged shortest path)", "oracle")
RANDOM = Method("Random + perfect stopping", "random+perfect-stopping", "Random")
SAVI = Method("SAVi", "savi", "SAVi")
BASELINES = (
    RANDOM,
    Method("ObjectGoal RL + perfect stopping", "objectgoal+perfect-stopping", "ObjectGoal RL"),
    Method("Gan et al.", "gan", "Gan et al."),
    Method("Chen et al. (AV-Nav)", "chen", "Chen et al."),
    Method("AV-WaN", "avwan", "AV-WaN"),
    Method("SMT + Audio", "smt", "SMT+Audio"),
)
METHODS = (ORACLE, *BASELINES, SAVI)
"""Table 1 and 2 rows, in the paper's order (the oracle first: it bounds every other row)."""

FULL_SAVI = Method("Full model", "savi", "Full model")
ABLATIONS = (
    Method("C_t only (c-only)", "savi", "C_t-only", "c-only"),
    Method("L_t only (l-only)", "savi", "L_t-only", "l-only"),
    Method("without aggregation (no-aggregation)", "savi", "w/o aggregation", "no-aggregation"),
    Method("GRU instead of the transformer (gru)", "savi", "SAVi w/ RNN+MLP", "gru"),
    Method("off-policy location predictor (off-policy)", "savi", None, "off-policy"),
    Method("random category at the start (random-category)", "savi", None, "random-category"),
)
ORACLE_DESCRIPTOR = Method("true category and location (oracle-descriptor)", "savi", None, "oracle-descriptor")
TABLE3_METHODS = (FULL_SAVI, *ABLATIONS, ORACLE_DESCRIPTOR)
HEARD_ORACLE_METHODS = (replace(SAVI, title="Full model"), ORACLE_DESCRIPTOR)
"""The oracle descriptor in the paper's setting for it (heard sounds), beside the full model."""

PAPER_TABLES = {"heard": TABLE1_HEARD, "unheard": TABLE1_UNHEARD, "distractor": TABLE2_DISTRACTOR}
PAPER_SETTING = ("SoundSpaces' Matterport3D scans; every learning agent trained for 300M steps (ObjectGoal RL "
                 "800M), no intervals")
COLUMNS = ("Method", "Entry", *METRIC_LABELS.values(), "Budget", "Seeds", "Made on", "Status")


def markdown_table(header: tuple[str, ...] | list[str], rows: list[list[str]]) -> list[str]:
    """Lines of a markdown table (cells must not hold '|')."""
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(row) + " |" for row in rows)]


def _paper_cell(value: float | None) -> str:
    return "-" if value is None else f"*{value:.1f}*"


def paper_row(table: PaperTable, name: str | None) -> list[str] | None:
    """The paper's row ``name`` of ``table`` in italics, or None when the paper has no such row."""
    if name is None or name not in table.rows:
        return None
    return ["", "*paper*", *(_paper_cell(v) for v in table.rows[name]), "", "", "", ""]


def notes(entry: dict) -> str:
    """Status plus what a reader must know: privileged inputs, acoustics other than the current ones."""
    flags = [entry["status"]]
    if acoustics_recorded(entry) != ACOUSTICS_VERSION:
        flags.append(f"acoustics {acoustics_recorded(entry)}, not {ACOUSTICS_VERSION}")
    keys = [k for k in entry["privileged_keys"] if not (entry["perfect_stopping"] and k == "on_view_point")]
    if keys:
        flags.append("privileged: " + ", ".join(keys))
    return "; ".join(flags)


def seeds_text(entry: dict, results: dict) -> str:
    """'train 0, eval 0': the training seed (when trained) and the evaluation seed."""
    trained = (entry.get("budget") or {}).get("training_seed")
    return (f"train {trained}, " if trained is not None else "") + f"eval {results['seed']}"


def entry_cells(sources: Sources, entry: dict) -> list[str]:
    """Entry name, the five metrics, budget, seeds, homes and status of one entry."""
    results = sources.results(entry)
    return [f"{entry_label(entry)} {entry['agent_version']}",
            *(format_metric(m, results["aggregate"][m]) for m in METRICS), budget_text(entry),
            seeds_text(entry, results), f"{results['preset']}, {homes_of(entry)}, {acoustics_recorded(entry)}",
            notes(entry)]


def current_entry(sources: Sources, task: str, method: Method) -> dict | None:
    """The method's entry on ``task`` made on the current homes, if any."""
    found = [e for e in sources.find(task, method.label, method.ablation) if is_current(e)]
    return found[0] if found else None


def method_rows(sources: Sources, task: str, method: Method, paper: PaperTable) -> list[list[str]]:
    """Our row for ``method`` on ``task`` (or a 'not yet' row) and the paper's row under it."""
    entry = current_entry(sources, task, method)
    if entry is not None:
        rows = [[method.title, *entry_cells(sources, entry)]]
    else:
        older = [homes_of(e) for e in sources.find(task, method.label, method.ablation)]
        where = None if older else _why_not_yet(sources, task, method)
        why = (f"not yet (an entry made on homes {', '.join(older)} is listed apart)" if older
               else f"not yet ({where})" if where else "not yet")
        rows = [[method.title, why, *[""] * (len(COLUMNS) - 2)]]
    paper_line = paper_row(paper, method.paper)
    if paper_line is None and method.ablation in PAPER_DIFFERENCES:
        paper_line = ["", f"*paper: {PAPER_DIFFERENCES[method.ablation][0]}*", *[""] * (len(COLUMNS) - 2)]
    return rows + ([paper_line] if paper_line else [])


def _why_not_yet(sources: Sources, task: str, method: Method) -> str | None:
    """Where a method without an entry on ``task`` stands in the reproduction plan beside the boards
    (``plan.toml``): its run trained or training, or the command that makes the entry; None without a plan."""
    from savibench.reproduce import NO_ABLATION, run_folder, trained
    from savibench.train.stages import stage_folders

    plan = sources.plan
    if plan is None:
        return None
    agent, perfect_stopping = method.label.split("+")[0], method.label.endswith("+perfect-stopping")
    for entry in plan.entries:
        if (entry.agent, entry.ablation, entry.perfect_stopping) == (agent, method.ablation, perfect_stopping) \
                and task in entry.tasks:
            run = run_folder(plan, entry, entry.seeds[0])
            if trained(run):
                return f"`runs/{run.name}` is trained; its {task} evaluation is not entered yet"
            if any(folder.records() for folder in stage_folders(run)):  # committed metrics, not checkpoints
                return f"`runs/{run.name}` is training; the training table says how far it got"
            flag = f" --ablation {method.ablation or NO_ABLATION}" if any(e.ablation for e in plan.entries
                                                                             if e.agent == agent) else ""
            return f"`savibench reproduce --agent {agent} --task {task}{flag}` makes it"
    return "not in the reproduction plan"


def _caption(sources: Sources, task: str, methods: tuple[Method, ...], paper: PaperTable) -> list[str]:
    entries = [e for m in methods if (e := current_entry(sources, task, m)) is not None]
    episodes = sorted({e["num_episodes"] for e in entries})
    presets = sorted({sources.results(e)["preset"] for e in entries})
    acoustics = sorted({acoustics_recorded(e) for e in entries})
    ours = (f"{', '.join(map(str, episodes))} test episodes of task `{task}` (`tasks/{task}.toml`), "
            f"{', '.join(presets)} preset, {versions_text(GENERATOR_VERSION, ', '.join(acoustics))}" if entries
            else f"no entry of task `{task}` on homes {GENERATOR_VERSION} yet")
    return [f"Ours: {ours}. Success, SPL, SNA and SWS in %, DTG in metres: mean [95 % interval, bootstrap clustered "
            "by scene]. Budget: env steps of training (both stages for two-stage agents) or offline pairs, as the "
            "entry records it. *verified*: the leaderboard re-ran the agent and got the same actions; *replayed*: "
            "the stored actions replay to the stored metrics.",
            "", f"*Paper* rows: {paper.source}; {PAPER_SETTING}.", ""]


def navigation_table(sources: Sources, task: str, methods: tuple[Method, ...], paper: PaperTable) -> list[str]:
    """The caption and the table of ``methods`` on ``task``, each with the paper's row beside it."""
    rows = [row for method in methods for row in method_rows(sources, task, method, paper)]
    return [*_caption(sources, task, methods, paper), *markdown_table(COLUMNS, rows), ""]


def table1(sources: Sources) -> list[str]:
    """Table 1: heard and unheard sounds."""
    lines = ["## Table 1: heard and unheard sounds", "",
             "The paper's Random row is shown as printed, though its SPL (3.5) exceeds its Success (1.4), which SPL "
             "cannot do (SPL counts successes only, each weighted by at most 1).", "",
             "The two tasks share their episodes (homes, starts, goals, sound durations) and differ only in the "
             "goal's sound (`sound_split` of `tasks/*.toml`), so agents that do not listen (Oracle, Random, "
             "ObjectGoal RL) have the same row in both.", ""]
    for task in ("heard", "unheard"):
        lines += [f"### {task.capitalize()} sounds", "", *navigation_table(sources, task, METHODS, PAPER_TABLES[task])]
    return lines


def table2(sources: Sources) -> list[str]:
    """Table 2: unheard sounds with a distractor."""
    return ["## Table 2: unheard sounds with an unheard distractor sound", "",
            "The task gives every agent the target's category (one-hot) as the paper does. The paper has no "
            "Random, ObjectGoal or Gan et al. row here.", "",
            *navigation_table(sources, "distractor", METHODS, TABLE2_DISTRACTOR)]


def table3(sources: Sources) -> list[str]:
    """Table 3: SAVi's ablations on unheard sounds (rows 'not yet' until their entries exist), then the oracle
    descriptor on heard sounds, where the paper measured it."""
    prose = [f"{ablation}: {source}" for ablation, (_, source) in PAPER_DIFFERENCES.items()]
    return ["## Table 3: SAVi's ablations (unheard sounds)", "",
            "An ablation's entry is the agent `savi` with that variant (`savibench train --agent savi --ablation "
            "NAME`; on the boards `savi/NAME`). Rows of the paper given only as a difference to the full model "
            "(*paper:* lines) come from its text: " + "; ".join(prose) + ".", "",
            *navigation_table(sources, "unheard", TABLE3_METHODS, TABLE3_ABLATIONS),
            "### The true descriptor on heard sounds", "",
            f"The paper measured the oracle descriptor on heard sounds only ({ORACLE_DESCRIPTOR_HEARD_SPL:.0f} % SPL "
            f"against SAVi's {TABLE1_HEARD.rows[SAVI.paper][METRICS.index('spl')]:.0f} %); the same run, evaluated "
            "there:", "",
            *navigation_table(sources, "heard", HEARD_ORACLE_METHODS, TABLE1_HEARD)]


def _known(entry: dict) -> bool:
    return any(entry_label(entry) in (m.label, f"{m.label}/{m.ablation}") for m in (*METHODS, *TABLE3_METHODS))


def older_entries(sources: Sources) -> list[str]:
    """Entries made on older homes, apart from the tables, flagged; or a line saying there are none."""
    rows = [[task, *entry_cells(sources, e)] for task in NAVIGATION_TASKS for e in sources.entries(task)
            if not is_current(e)]
    head = ["## Entries made on older homes", ""]
    if not rows:
        return [*head, f"None: every entry was made on the current homes ({GENERATOR_VERSION}).", ""]
    return [*head, f"These were made on homes other than the current {GENERATOR_VERSION} and are not comparable with "
            "the tables above (other scenes, other episodes). They were replayed when they were submitted; this "
            "simulator cannot replay them.", "",
            *markdown_table(("Task", *COLUMNS[1:]), rows), ""]


def other_entries(sources: Sources) -> list[str]:
    """Current-homes entries of agents the paper's tables do not have (diagnostics), if any."""
    rows = [[task, *entry_cells(sources, e)] for task in NAVIGATION_TASKS for e in sources.entries(task)
            if is_current(e) and not _known(e)]
    if not rows:
        return []
    return ["## Other entries on the boards", "", "Agents outside the paper's tables (diagnostics), current homes.",
            "", *markdown_table(("Task", *COLUMNS[1:]), rows), ""]
