"""Declarative task files (TOML) in ``tasks/``: which homes, which sounds, which distractors.

A task names the scene split, the sound split (heard = the train third of each clip, unheard = the
test third), the distractor set, the episode count, the step limit, the preset and the observation
keys an agent receives. ``load_task`` accepts a task name or a path to a TOML file, so users can
write their own. Task files are looked up in ``$SAVIBENCH_TASKS``, else in the copy of ``tasks/`` that an installed
wheel carries (``savibench/_tasks``), else in the repository's ``tasks/`` (a checkout or an editable install).
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass
from pathlib import Path

from savibench.errors import SavibenchError, unknown
from savibench.sim.presets import PRESETS, SPLIT_SIZES

OBSERVATION_KEYS = ("rgb", "depth", "spectrogram", "pose", "category")
SOUND_SPLITS = ("train", "val", "test")
DISTRACTOR_SETS = ("none", "train", "val", "test")
ATTACKERS = ("none", "scripted")


@dataclass(frozen=True)
class Task:
    """A validated task definition."""

    name: str
    description: str
    scene_split: str
    sound_split: str
    distractors: str
    episodes: int
    max_steps: int
    preset: str
    observations: tuple[str, ...]
    per_distractor_type: bool = False
    attacker: str = "none"
    path: str = ""

    @property
    def has_distractor(self) -> bool:
        """Whether episodes carry a distractor sound."""
        return self.distractors != "none"

    def require_observations(self, keys, reader: str) -> None:
        """Raise a one-line error naming ``reader`` if any of ``keys`` is not an observation of this task."""
        missing = [key for key in keys if key not in self.observations]
        if missing:
            raise SavibenchError(f"{reader} needs observation {missing[0]!r}, which task {self.name!r} does not "
                                 f"give ({', '.join(self.observations)}).")


_SCHEMA: dict[str, tuple[type, tuple | None]] = {
    "name": (str, None), "description": (str, None), "scene_split": (str, tuple(SPLIT_SIZES)),
    "sound_split": (str, SOUND_SPLITS), "distractors": (str, DISTRACTOR_SETS), "episodes": (int, None),
    "max_steps": (int, None), "preset": (str, tuple(PRESETS)), "observations": (list, OBSERVATION_KEYS),
    "per_distractor_type": (bool, None), "attacker": (str, ATTACKERS),
}  # fmt: skip
_OPTIONAL = {"per_distractor_type", "attacker"}


PACKAGED_TASKS = Path(__file__).resolve().parent / "_tasks"
"""Where a wheel installs the task files (``pyproject.toml`` maps package ``savibench._tasks`` to ``tasks/``)."""
REPOSITORY_TASKS = Path(__file__).resolve().parents[1] / "tasks"
"""The repository's ``tasks/``, used by a checkout and an editable install."""


def tasks_dir() -> Path:
    """The folder holding the task files: ``$SAVIBENCH_TASKS``, else :data:`PACKAGED_TASKS` if it exists, else
    :data:`REPOSITORY_TASKS`."""
    env = os.environ.get("SAVIBENCH_TASKS")
    if env:
        folder = Path(env)
    else:
        folder = PACKAGED_TASKS if PACKAGED_TASKS.is_dir() else REPOSITORY_TASKS
    if not folder.is_dir():
        raise SavibenchError(f"task folder {folder} does not exist; set SAVIBENCH_TASKS to the folder with the "
                             "task TOML files (the repository's tasks/).")
    return folder


def task_names() -> list[str]:
    """Names of the task files in :func:`tasks_dir`."""
    return sorted(p.stem for p in tasks_dir().glob("*.toml"))


def _check(path: Path, data: dict) -> dict:
    for key in data:
        if key not in _SCHEMA:
            raise SavibenchError(f"task file {path}: unknown key {key!r}; allowed keys: {', '.join(_SCHEMA)}.")
    for key, (kind, allowed) in _SCHEMA.items():
        if key not in data:
            if key in _OPTIONAL:
                continue
            raise SavibenchError(f"task file {path}: missing key {key!r}.")
        value = data[key]
        if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
            raise SavibenchError(f"task file {path}: key {key!r} must be a {kind.__name__}, got {value!r}.")
        values = value if isinstance(value, list) else [value]
        if allowed is not None and any(v not in allowed for v in values):
            bad = next(v for v in values if v not in allowed)
            raise SavibenchError(f"task file {path}: key {key!r} has {bad!r}; allowed: {', '.join(allowed)}.")
    if data["episodes"] < 1 or data["max_steps"] < 1:
        raise SavibenchError(f"task file {path}: 'episodes' and 'max_steps' must be positive.")
    return data


def load_task(name: str) -> Task:
    """The task called ``name`` (a file in :func:`tasks_dir`) or read from the TOML file at path ``name``."""
    path = Path(name)
    if path.suffix != ".toml":
        names = task_names()
        if name not in names:
            raise unknown("task", name, names)
        path = tasks_dir() / f"{name}.toml"
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise SavibenchError(f"task file {path} does not exist.") from None
    except tomllib.TOMLDecodeError as exc:
        raise SavibenchError(f"task file {path} is not valid TOML: {exc}.") from None
    data = _check(path, data)
    return Task(**{**data, "observations": tuple(data["observations"]), "path": str(path)})
