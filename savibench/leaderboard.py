"""Leaderboards: accept a results file only after replaying it, then rank, show and compare entries.

A submission is replayed first: every episode's actions are stepped through the simulator and the
metrics it reports must equal the file's, episode by episode and in the aggregate.
Replay proves the arithmetic, not who produced the actions, so an entry whose agent is installed
here (with its checkpoint, if it needs one) is also re-run by the leaderboard; identical actions
mark it *verified*, otherwise it is *replayed*. On disk, under ``root``::

    TASK.json                        {"task": ..., "entries": [...]}, one entry per agent and stopping setting
    TASK.md                          the ranked table with 95 % intervals, status and flags
    results/TASK/AGENT-HASH.json     each accepted results file, named by its content hash

Example::

    entry = submit(Path("results-savi-unheard.json"))      # validates, replays, re-runs where it can
    print(compare("unheard", "savi", "random+perfect-stopping", Path("leaderboards")))
"""

from __future__ import annotations

import datetime
import hashlib
import json
import re
from contextlib import contextmanager
from pathlib import Path

from rich.table import Table

from savibench.agents import find_agents, get_plugin, shipped_checkpoint
from savibench.envs.audionav import make_batch
from savibench.envs.core import NavigationBatch
from savibench.envs.runtime import TaskRuntime
from savibench.episodes import episodes_hash
from savibench.errors import SavibenchError, unknown
from savibench.evaluate import EvalConfig, evaluate
from savibench.metrics import EPISODE_METRICS, METRICS, PairedDifference, aggregate, episode_metrics, paired_difference
from savibench.results import load_results
from savibench.sim.acoustics import ACOUSTICS_VERSION
from savibench.sim.cache import atomic_write_bytes
from savibench.sim.presets import GENERATOR_VERSION
from savibench.sim.scene import Scene

REPLAY_TOLERANCE = 1e-9
"""Largest difference between a stored and a replayed number that still counts as equal."""

VERIFIED, REPLAYED = "verified", "replayed"
DEFAULT_ROOT = Path("leaderboards")
METRIC_LABELS = {"success": "Success", "spl": "SPL", "sna": "SNA", "dtg": "DTG (m)", "sws": "SWS"}
_FILE_NAME = re.compile(r"[A-Za-z0-9_.+-]+")


# --- replay ------------------------------------------------------------------------------------
def results_runtime(results: dict) -> TaskRuntime:
    """The task runtime a results file was evaluated on: its task, split and episode dataset."""
    return TaskRuntime(results["task"], results["split"], task_episodes=results["dataset"].get("num_task_episodes"))


def replay_batch(runtime: TaskRuntime, num_envs: int = 1) -> NavigationBatch:
    """A batch that steps ``runtime``'s episodes without observations (replay needs no views or audio).

    Scenes the runtime has already loaded are reused; others are loaded without their views.
    """
    return make_batch(runtime, num_envs, observation_keys=())


def replay_path(runtime: TaskRuntime, episode_id: str, actions: list[int]) -> tuple[Scene, list[tuple[int, int]]]:
    """The episode's scene and its (node, heading) pose at the start and after each action, until it ends."""
    batch = replay_batch(runtime)
    batch.reset_env(0, runtime.episode(episode_id))
    state = batch.states[0]
    poses = [(state.node, state.heading)]
    for action in actions:
        if state.done:
            break
        batch.step([action], [0])
        poses.append((state.node, state.heading))
    return state.scene, poses


def _play(runtime: TaskRuntime, records: list[dict], num_envs: int) -> dict[str, dict | str]:
    """Step every record's actions; per episode id its replayed metrics, or why its actions do not fit."""
    batch = replay_batch(runtime, num_envs)
    pending = list(records)[::-1]
    running: dict[int, tuple[dict, int]] = {}  # slot -> (record, actions applied so far)
    free = list(range(num_envs))[::-1]
    replayed: dict[str, dict | str] = {}
    while pending or running:
        while pending and free:
            record = pending.pop()
            if not record["actions"]:
                replayed[record["episode_id"]] = "has no actions"
                continue
            slot = free.pop()
            batch.reset_env(slot, runtime.episode(record["episode_id"]))
            running[slot] = (record, 0)
        if not running:
            continue
        slots = list(running)
        actions = [record["actions"][applied] for record, applied in running.values()]
        _, terminated, truncated, _ = batch.step(actions, slots)
        for slot, done in zip(slots, terminated | truncated, strict=True):
            record, applied = running.pop(slot)
            applied += 1
            total = len(record["actions"])
            if done and applied < total:
                replayed[record["episode_id"]] = f"ended after action {applied} of {total}"
            elif done:
                replayed[record["episode_id"]] = episode_metrics(batch.outcome(slot))
            elif applied == total:
                replayed[record["episode_id"]] = f"still running after all {total} actions (no STOP, not truncated)"
            else:
                running[slot] = (record, applied)
                continue
            free.append(slot)
    return replayed


def _differs(stored: object, value: float) -> bool:
    if not isinstance(stored, int | float) or isinstance(stored, bool):
        return True
    return not abs(float(stored) - value) <= REPLAY_TOLERANCE


def _episode_mismatches(records: list[dict], runtime: TaskRuntime, num_envs: int) -> list[str]:
    mismatches, known, seen = [], [], set()
    for record in records:
        episode_id = record["episode_id"]
        if episode_id in seen:
            mismatches.append(f"{episode_id}: listed more than once")
        elif episode_id not in runtime.by_id:
            mismatches.append(f"{episode_id}: unknown episode id for task {runtime.task.name!r} on split "
                              f"{runtime.split!r}")
        else:
            known.append(record)
        seen.add(episode_id)
    replayed = _play(runtime, known, num_envs)
    for record in known:
        episode_id = record["episode_id"]
        scene_id = runtime.episode(episode_id).scene_id
        if record["scene_id"] != scene_id:
            mismatches.append(f"{episode_id}: scene_id stored {record['scene_id']!r} vs replayed {scene_id!r}")
        outcome = replayed[episode_id]
        if isinstance(outcome, str):
            mismatches.append(f"{episode_id}: actions {outcome}")
            continue
        mismatches += [f"{episode_id}: {metric} stored {record[metric]!r} vs replayed {outcome[metric]!r}"
                       for metric in EPISODE_METRICS if _differs(record[metric], outcome[metric])]
    return mismatches


def _aggregate_mismatches(results: dict) -> list[str]:
    try:
        recomputed = aggregate(results["episodes"], seed=results["seed"])
    except (SavibenchError, TypeError, ValueError) as exc:
        return [f"aggregate: cannot be recomputed from the episodes ({exc})"]
    mismatches = []
    for metric, summary in recomputed.items():
        stored = results["aggregate"].get(metric)
        if not isinstance(stored, dict):
            mismatches.append(f"aggregate.{metric}: missing")
            continue
        mismatches += [f"aggregate.{metric}.{stat}: stored {stored.get(stat)!r} vs recomputed {value!r}"
                       for stat, value in summary.items() if _differs(stored.get(stat), value)]
    return mismatches


def replay(results: dict, runtime: TaskRuntime | None = None, num_envs: int = 16) -> list[str]:
    """Re-play every episode's actions in the simulator; returns the mismatches (empty: the file holds).

    Each mismatch names the episode (or aggregate) and the stored versus replayed value. Actions must
    end exactly where the episode ends (STOP or truncation). ``runtime`` defaults to the task, split
    and dataset named in ``results``; ``num_envs`` episodes are stepped together.
    """
    runtime = runtime or results_runtime(results)
    records = results["episodes"]
    if not records:
        return ["episodes: the file holds no episodes"]
    mismatches = _episode_mismatches(records, runtime, num_envs)
    ids = [r["episode_id"] for r in records]
    if len(set(ids)) == len(ids) and all(i in runtime.by_id for i in ids):
        dataset = episodes_hash([runtime.episode(i) for i in ids])
        if results["dataset"].get("episodes_hash") != dataset:
            mismatches.append(f"dataset.episodes_hash: stored {results['dataset'].get('episodes_hash')!r} vs "
                              f"replayed {dataset!r}")
    return mismatches + _aggregate_mismatches(results)


# --- verification by re-running the agent -------------------------------------------------------
def _file_sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _checkpoint_problem(agent: dict, task: str) -> str | None:
    checkpoint = agent.get("checkpoint")
    if checkpoint is None and agent.get("checkpoint_shipped"):
        try:
            shipped = shipped_checkpoint(get_plugin(agent["name"]).load(), task)
        except SavibenchError as exc:
            return str(exc)
        if shipped is None or _file_sha256(Path(shipped)) != agent.get("checkpoint_sha256"):
            return f"the installed {agent['name']} does not ship the checkpoint that was evaluated (sha256 differs)"
        return None
    if checkpoint is None:
        return None
    if not Path(checkpoint).is_file():
        return f"checkpoint {checkpoint} is not available here"
    expected = agent.get("checkpoint_sha256")
    if expected and _file_sha256(Path(checkpoint)) != expected:
        return f"checkpoint {checkpoint} is not the one evaluated (sha256 differs)"
    return None


def verify_by_rerun(results: dict) -> tuple[str, str]:
    """Re-run the results' agent on the same episodes and seed: (status, why), status verified or replayed.

    Needs the agent plugin installed and its checkpoint (if it uses one) present with the recorded
    hash; the re-run must give identical actions in every episode.
    """
    agent = results["agent"]
    try:
        get_plugin(agent["name"])
    except SavibenchError:
        return REPLAYED, f"agent {agent['name']!r} is not installed here"
    problem = _checkpoint_problem(agent, results["task"])
    if problem:
        return REPLAYED, problem
    config = EvalConfig(task=results["task"], agent=agent["name"], checkpoint=agent.get("checkpoint"),
                        num_episodes=len(results["episodes"]), seed=results["seed"],
                        perfect_stopping=results["perfect_stopping"])
    try:
        rerun = evaluate(config)
    except SavibenchError as exc:
        return REPLAYED, f"re-run failed: {exc}"
    actions = {r["episode_id"]: r["actions"] for r in rerun["episodes"]}
    differing = [r["episode_id"] for r in results["episodes"] if actions.get(r["episode_id"]) != r["actions"]]
    if differing:
        return REPLAYED, f"re-run gave other actions in {len(differing)} episodes (first {differing[0]})"
    return VERIFIED, f"re-run of {agent['name']} gave identical actions in all {len(actions)} episodes"


# --- submission -------------------------------------------------------------------------------
def _safe_name(kind: str, value: str) -> str:
    if not _FILE_NAME.fullmatch(value):
        raise SavibenchError(f"{kind} name {value!r} cannot name a leaderboard file; use letters, digits, "
                             "'.', '_', '+' and '-'.")
    return value


def board_path(task: str, root: Path = DEFAULT_ROOT) -> Path:
    """Where the leaderboard JSON of ``task`` lives."""
    return Path(root) / f"{_safe_name('task', task)}.json"


def load_board(task: str, root: Path = DEFAULT_ROOT) -> dict:
    """The leaderboard of ``task`` (``{"task", "entries"}``); empty when none exists yet."""
    path = board_path(task, root)
    if not path.exists():
        return {"task": task, "entries": []}
    try:
        board = json.loads(path.read_text())
    except ValueError as exc:
        raise SavibenchError(f"leaderboard {path} is not JSON ({exc}); restore it from version control.") from None
    if not isinstance(board, dict) or not isinstance(board.get("entries"), list):
        raise SavibenchError(f"leaderboard {path} has no 'entries' list; restore it from version control.")
    return board


def no_entries(task: str, root: Path) -> SavibenchError:
    """The error for a task without a leaderboard under ``root``: where it looked and how to look elsewhere."""
    path = board_path(task, root).resolve()
    found = "is empty" if path.exists() else "does not exist"
    return SavibenchError(f"no leaderboard entries for task {task!r}: {path} {found}; point --root at the folder "
                          f"holding {path.name} (a checkout's leaderboards/), or submit a results file with "
                          "`savibench leaderboard submit RESULTS`.")


def entry_label(entry: dict) -> str:
    """How an entry is named in tables and on the command line: agent, '/VARIANT' for a named variant (e.g.
    'savi/c-only', an ablation), plus '+perfect-stopping' if used."""
    variant = f"/{entry['variant']}" if entry.get("variant") else ""
    return entry["agent"] + variant + ("+perfect-stopping" if entry["perfect_stopping"] else "")


def results_label(results: dict) -> str:
    """:func:`entry_label` of the entry a results file makes, e.g. 'savi/oracle-descriptor'."""
    return entry_label({"agent": results["agent"]["name"], "variant": results["agent"].get("variant"),
                        "perfect_stopping": results["perfect_stopping"]})


def _entry(results: dict, stored: str, status: str, detail: str) -> dict:
    return {
        "task": results["task"], "agent": results["agent"]["name"], "agent_version": results["agent"]["version"],
        **({"variant": results["agent"]["variant"]} if results["agent"].get("variant") else {}),
        "aggregate": results["aggregate"], "budget": results["budget"], "results": stored,
        "status": status, "status_detail": detail, "privileged_keys": list(results["privileged_keys"]),
        "perfect_stopping": bool(results["perfect_stopping"]), "num_episodes": len(results["episodes"]),
        "dataset": results["dataset"].get("episodes_hash"), "date": results["date"],
        "submitted": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "generator_version": results["simulator"].get("generator_version"),
        "acoustics_version": results["simulator"].get("acoustics_version"),
        "listens": agent_listens(results["agent"]["name"]),
    }


def agent_listens(name: str) -> bool | None:
    """Whether the installed agent ``name`` reads the spectrogram (so its results depend on the acoustics);
    None when no such agent is installed or it fails to load."""
    plugin = find_agents().get(name)
    if plugin is None:
        return None
    try:
        cls = plugin.load()
    except SavibenchError:  # installed but broken: say nothing rather than guess
        return None
    keys = (*getattr(cls, "observation_keys", ()), *getattr(cls, "optional_observation_keys", ()))
    return "spectrogram" in keys


def _refuse(path: Path, results: dict, mismatches: list[str]) -> SavibenchError:
    made_with = results["simulator"].get("generator_version")
    hint = (f" (made with simulator {made_with}, this is {GENERATOR_VERSION})" if made_with != GENERATOR_VERSION
            else "; the file was edited or was not produced by this simulator")
    return SavibenchError(f"{path}: replay disagrees with the file in {len(mismatches)} place"
                          f"{'s' if len(mismatches) != 1 else ''}, first {mismatches[0]}{hint}.")


@contextmanager
def _board_lock(root: Path):
    """Hold an exclusive lock on ``root``'s boards while one is read, changed and written (POSIX ``flock``; where
    the platform has none, no lock)."""
    try:
        import fcntl
    except ImportError:  # Windows
        yield
        return
    root.mkdir(parents=True, exist_ok=True)
    with open(root / ".savibench-board.lock", "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def submit(results_path: Path, root: Path = DEFAULT_ROOT, verify: bool = True,
           runtime: TaskRuntime | None = None) -> dict:
    """Validate, replay and (where possible) re-run a results file, then add it to its task's leaderboard.

    Refuses an incomplete file or one whose replay disagrees (one line naming the first mismatch and
    the count). A resubmission of the same agent and perfect-stopping setting replaces its entry.
    ``runtime`` defaults to the file's task, split and dataset. Returns the new entry.
    """
    results_path = Path(results_path)
    results = load_results(results_path)
    if not results["complete"]:
        raise SavibenchError(f"{results_path} is incomplete ({len(results['episodes'])} episodes so far); finish "
                             "the evaluation first (re-running it with the same --out resumes it).")
    if results.get("ablated_observations"):
        raise SavibenchError(f"{results_path} is an ablation (zeroed {', '.join(results['ablated_observations'])}), "
                             "not the task; compare it with `savibench leaderboard compare` instead of submitting it.")
    task, agent = _safe_name("task", results["task"]), _safe_name("agent", results["agent"]["name"])
    mismatches = replay(results, runtime)
    if mismatches:
        raise _refuse(results_path, results, mismatches)
    status, detail = verify_by_rerun(results) if verify else (REPLAYED, "re-run not requested")
    content = results_path.read_bytes()
    stored = f"results/{task}/{agent}-{hashlib.sha256(content).hexdigest()[:12]}.json"
    atomic_write_bytes(Path(root) / stored, content)
    entry = _entry(results, stored, status, detail)
    with _board_lock(Path(root)):  # two submissions at once (e.g. two `reproduce` jobs) must not lose an entry
        board = load_board(task, root)
        replaced = [e for e in board["entries"] if entry_label(e) == entry_label(entry)]
        board["entries"] = [e for e in board["entries"] if entry_label(e) != entry_label(entry)] + [entry]
        board["entries"].sort(key=lambda e: -e["aggregate"]["success"]["mean"])
        atomic_write_bytes(board_path(task, root), (json.dumps(board, indent=1) + "\n").encode())
        atomic_write_bytes(Path(root) / f"{task}.md", board_markdown(board).encode())
        for old in replaced:
            if old["results"] != stored:
                (Path(root) / old["results"]).unlink(missing_ok=True)
    return entry


# --- tables -----------------------------------------------------------------------------------
def format_metric(metric: str, summary: dict) -> str:
    """``24.8 [21.9, 27.6]``: a fraction as a percentage (DTG in metres) with its 95 % interval."""
    scale = 1.0 if metric == "dtg" else 100.0
    return f"{summary['mean'] * scale:.1f} [{summary['ci_low'] * scale:.1f}, {summary['ci_high'] * scale:.1f}]"


def _flags(entry: dict) -> str:
    flags = ["perfect stopping"] if entry["perfect_stopping"] else []
    made_on = entry.get("generator_version")
    if made_on != GENERATOR_VERSION:  # an entry from older homes is kept, but never passed off as a current one
        flags.append(f"made on homes {made_on}, not {GENERATOR_VERSION}" if made_on
                     else "homes' generator not recorded")
    # The board records the acoustics from a2 on; every entry submitted before was made on a1.
    heard_on = entry.get("acoustics_version", "a1")
    listens = entry["listens"] if entry.get("listens") is not None else agent_listens(entry["agent"])
    if heard_on != ACOUSTICS_VERSION and listens is not False:  # what a listening agent heard has changed
        flags.append(f"{'listens' if listens else 'may listen (agent not installed)'}, made on acoustics "
                     f"{heard_on}, not {ACOUSTICS_VERSION}")
    # perfect stopping reads on_view_point for the agent; the flag above already says so
    keys = [k for k in entry["privileged_keys"] if not (entry["perfect_stopping"] and k == "on_view_point")]
    if keys:
        flags.append("privileged: " + ", ".join(keys))
    return "; ".join(flags)


def budget_amount(budget: dict) -> str | None:
    """How much training a results file's ``budget`` records: ``2.00M steps``, ``20k offline pairs``; None if none."""
    steps = budget.get("training_steps")
    if steps is None:
        return None
    text = f"{steps / 1e6:.2f}M steps" if steps >= 1e5 else f"{steps} steps"
    if budget.get("training_pairs"):  # trained offline (a supervised module), not with env steps
        pairs = f"{budget['training_pairs'] / 1e3:g}k offline pairs"
        text = f"{pairs} + {text}" if steps else pairs
    return text


def budget_text(entry: dict) -> str:
    """The training budget of a leaderboard entry or results file, e.g. ``0.91M steps (cpu preset, 1.5 h, seed 0)``;
    a two-stage agent's says what each stage adds (``2 stages: 0.72M + 1.00M``)."""
    budget = entry.get("budget") or {}
    text = budget_amount(budget)
    if text is None:
        return "-"
    details = [f"{budget['training_preset']} preset"] if budget.get("training_preset") else []
    if budget.get("training_epochs"):  # the epoch the evaluated weights were saved at (best.pt: the best on val)
        details.append(f"weights of epoch {budget['training_epochs']}")
    if budget.get("training_stage_steps"):  # each stage's env steps behind the weights (stage 2 from stage 1's best)
        details.append(f"{len(budget['training_stage_steps'])} stages: "
                       + " + ".join(f"{steps / 1e6:.2f}M" for steps in budget["training_stage_steps"]))
    if budget.get("training_task") and budget["training_task"] != entry.get("task"):
        details.insert(0, f"trained on {budget['training_task']}")
    if budget.get("training_wall_seconds"):
        details.append(f"{budget['training_wall_seconds'] / 3600:.1f} h")
    if budget.get("training_seed") is not None:
        details.append(f"seed {budget['training_seed']}")
    if budget.get("training_stop_warmup"):
        details.append(f"stop warm-up {budget['training_stop_warmup'] / 1e6:.2f}M")
    return f"{text} ({', '.join(details)})" if details else text


_COLUMNS = ("#", "Agent", *METRIC_LABELS.values(), "Episodes", "Budget", "Status", "Flags")


def _rows(board: dict) -> list[list[str]]:
    entries = sorted(board["entries"], key=lambda e: -e["aggregate"]["success"]["mean"])
    return [[str(rank), f"{entry_label(e)} {e['agent_version']}",
             *(format_metric(m, e["aggregate"][m]) for m in METRICS), str(e["num_episodes"]), budget_text(e),
             e["status"], _flags(e)] for rank, e in enumerate(entries, 1)]


def board_markdown(board: dict) -> str:
    """The leaderboard as a markdown table, ranked by Success."""
    lines = [f"# Leaderboard: {board['task']}", "",
             "Success, SPL, SNA and SWS in %, DTG in metres: mean [95 % bootstrap interval, clustered by scene]. "
             "Ranked by Success. *verified*: the leaderboard re-ran the agent and got the same actions; "
             "*replayed*: the actions replayed in the simulator give the stored metrics. Overlapping intervals "
             f"are no test: compare entries with `savibench leaderboard compare --task {board['task']} A B`.", "",
             "| " + " | ".join(_COLUMNS) + " |", "|" + "---|" * len(_COLUMNS)]
    lines += ["| " + " | ".join(row) + " |" for row in _rows(board)]
    return "\n".join(lines) + "\n"


def show(task: str, root: Path = DEFAULT_ROOT) -> Table:
    """The leaderboard of ``task`` as a rich table, ranked by Success."""
    board = load_board(task, root)
    if not board["entries"]:
        raise no_entries(task, root)
    table = Table(*_COLUMNS, title=f"{task}: mean and [95% CI], metrics in %, DTG in m")
    for row in _rows(board):
        # one value per line keeps the table readable in an 80-column terminal
        table.add_row(*(cell.replace(" [", "\n[") for cell in row))
    return table


# --- paired comparison ------------------------------------------------------------------------
def find_entry(board: dict, name: str) -> dict:
    """The entry called ``name``: its label, or its agent name when that names a single entry."""
    labels = [entry_label(e) for e in board["entries"]]
    exact = [e for e in board["entries"] if entry_label(e) == name]
    by_agent = [e for e in board["entries"] if e["agent"] == name]
    if exact or len(by_agent) == 1:
        return (exact or by_agent)[0]
    if by_agent:
        raise SavibenchError(f"agent {name!r} has {len(by_agent)} entries on {board['task']!r}; name one of "
                             f"{', '.join(entry_label(e) for e in by_agent)}.")
    raise unknown(f"entry on leaderboard {board['task']!r}", name, labels)


def _entry_results(board: dict, name: str, root: Path) -> dict:
    """The results behind entry ``name``, or the results file ``name`` itself (a path ending in .json)."""
    if name.endswith(".json"):
        return load_results(Path(name))
    if not board["entries"]:
        raise no_entries(board["task"], root)
    return load_results(Path(root) / find_entry(board, name)["results"])


def _dataset(results: dict) -> tuple:
    """What makes an episode id mean the same episode: task, split, dataset size and generator."""
    return (results["task"], results["split"], results["dataset"].get("num_task_episodes"),
            results["simulator"].get("generator_version"))


def compare(task: str, a: str, b: str, root: Path = DEFAULT_ROOT, metric: str = "success") -> PairedDifference:
    """Paired difference a − b of one metric over the episodes both entries ran (scene-clustered interval).

    ``a`` and ``b`` name entries of the task's board, or results files (paths ending in ``.json``).
    """
    if metric not in METRICS:
        raise unknown("metric", metric, METRICS)
    board = load_board(task, root)
    results_a, results_b = (_entry_results(board, name, root) for name in (a, b))
    if _dataset(results_a) != _dataset(results_b):
        raise SavibenchError(f"entries {a!r} and {b!r} were evaluated on different episode datasets "
                             f"({_dataset(results_a)} vs {_dataset(results_b)}); their episode ids do not pair up.")
    records_a, records_b = results_a["episodes"], results_b["episodes"]
    scene_of = {r["episode_id"]: r["scene_id"] for r in records_a + records_b}
    return paired_difference({r["episode_id"]: r[metric] for r in records_a},
                             {r["episode_id"]: r[metric] for r in records_b}, scene_of)
