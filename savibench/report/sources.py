"""What the report reads: the committed leaderboards, the results files behind their entries, and whether
each of those files replays.

An entry made on the current homes (:data:`savibench.sim.presets.GENERATOR_VERSION`) is used only if its
results file replays in this simulator (:func:`savibench.leaderboard.replay`); one that does not refuses the
whole report. A pass is remembered in the cache, keyed by the file's SHA-256 and the generator version,
so a second report reads it in seconds. Entries made on older homes cannot be replayed here (their scenes
are not the current ones): they were replayed on admission, and the report lists them apart, flagged.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

from savibench.errors import SavibenchError
from savibench.leaderboard import entry_label, load_board, replay
from savibench.results import load_results
from savibench.sim.cache import atomic_write_bytes, cache_dir
from savibench.sim.presets import GENERATOR_VERSION

NAVIGATION_TASKS = ("heard", "unheard", "distractor")


def homes_of(entry: dict) -> str:
    """The homes' generator version an entry was made on ('not recorded' when absent)."""
    return entry.get("generator_version") or "not recorded"


def entry_ablation(entry: dict) -> str | None:
    """The SAVi ablation an entry evaluates (its ``variant``, as results and leaderboards record it, or its
    budget's ``training_ablation``)."""
    return entry.get("variant") or entry.get("ablation") or (entry.get("budget") or {}).get("training_ablation")


def is_current(entry: dict) -> bool:
    """Made on the current homes: comparable with everything else made on them."""
    return entry.get("generator_version") == GENERATOR_VERSION


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _verdict_path(digest: str) -> Path:
    return cache_dir() / "replay-verdicts" / GENERATOR_VERSION / f"{digest}.json"


def check_replays(path: Path) -> None:
    """Refuse (one line) a results file whose replay disagrees with it; a pass is cached by content hash."""
    digest = _sha256(path)
    if _verdict_path(digest).is_file():
        return
    mismatches = replay(load_results(path))
    if mismatches:
        raise SavibenchError(f"{path}: replay disagrees with the file in {len(mismatches)} place"
                             f"{'s' if len(mismatches) != 1 else ''}, first {mismatches[0]}; the report uses only "
                             "results files that replay (restore the file from version control or remove its entry).")
    atomic_write_bytes(_verdict_path(digest), json.dumps({"results": path.name, "replayed": True}).encode())


@dataclass
class Sources:
    """The leaderboards under ``root`` and the results files behind their entries (loaded once each)."""

    root: Path
    replay: bool = True
    """Replay every current-homes results file the report uses (False: trust the entries, replayed on
    admission)."""
    boards: dict[str, dict] = field(default_factory=dict)
    _results: dict[str, dict] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        if not self.root.is_dir():
            raise SavibenchError(f"leaderboard folder {self.root} does not exist; point --root at a checkout's "
                                 "leaderboards/.")
        self.boards = {task: load_board(task, self.root) for task in (*NAVIGATION_TASKS, "matrix")}

    @functools.cached_property
    def plan(self):  # -> savibench.reproduce.Plan | None (imported when first asked)
        """The reproduction plan beside the boards (``plan.toml``), read and checked once; None where there is none."""
        from savibench.reproduce import load_plan

        path = self.root / "plan.toml"
        return load_plan(path) if path.is_file() else None

    def entries(self, task: str) -> list[dict]:
        """The entries of ``task``'s board, in board order."""
        return self.boards[task]["entries"]

    def find(self, task: str, label: str, ablation: str | None = None) -> list[dict]:
        """Entries of ``task`` labelled ``label`` (agent, '+perfect-stopping' if used) evaluating ``ablation``
        (None: the agent itself); an ablation may also be an agent named ``label-ablation``."""
        named = f"{label}-{ablation}" if ablation else None
        return [e for e in self.entries(task)  # the label without its '/variant', which entry_ablation reads
                if (entry_label({**e, "variant": None}) == label and entry_ablation(e) == ablation)
                or entry_label(e) == named]

    def results_path(self, entry: dict) -> Path:
        """Where the entry's results file lives."""
        return self.root / entry["results"]

    def results(self, entry: dict) -> dict:
        """The results file behind ``entry``; replayed first when it was made on the current homes."""
        path = self.results_path(entry)
        if not path.is_file():
            raise SavibenchError(f"{path} (results of the {entry_label(entry)} entry on {entry['task']}) is "
                                 "missing; restore it from version control.")
        return self.load(path, is_current(entry))

    def load(self, path: Path, current: bool) -> dict:
        """The results file at ``path`` (loaded once); replayed first when ``current`` (made on the current homes)."""
        key = Path(path).as_posix()
        if key not in self._results:
            if self.replay and current:
                check_replays(Path(path))
            self._results[key] = load_results(Path(path))
        return self._results[key]

    def run_results(self, path: Path) -> dict:
        """A results file committed under ``runs/``; replayed first when it was made on the current homes."""
        results = self.load(path, current=False)
        if self.replay and results["simulator"].get("generator_version") == GENERATOR_VERSION:
            check_replays(Path(path))
        return results

    def runs(self) -> Path:
        """The folder of committed training and diagnostic runs."""
        return self.root / "runs"
