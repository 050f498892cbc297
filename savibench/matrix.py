"""Success per goal category x distractor type, from a results file of the ``matrix`` task.

The matrix task repeats every distractor episode once per distractor sound of the test split
(episode ids end in ``-{distractor}``); its runtime maps each episode id back to the episode's
goal category and distractor sound.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from savibench.envs.runtime import TaskRuntime
from savibench.sim.semantics import CATEGORIES


def success_matrix(results: dict, runtime: TaskRuntime | None = None) -> tuple[list[str], list[str], np.ndarray]:
    """(categories, distractor types, table): mean success per (goal category, distractor type).

    Rows follow the category index order, columns are sorted by name; only categories and types
    with at least one episode record appear, and a cell without episodes is NaN. ``runtime`` maps
    episode ids to episodes; by default it is rebuilt from the results' task, split and episode count.
    """
    runtime = runtime or TaskRuntime(results["task"], results["split"],
                                     task_episodes=results["dataset"]["num_task_episodes"])
    cells: dict[tuple[str, str], list[float]] = defaultdict(list)
    for record in results["episodes"]:
        episode = runtime.episode(record["episode_id"])
        cells[episode.object_category, str(episode.distractor_sound_id)].append(float(record["success"]))
    categories = [c for c in CATEGORIES if any(c == category for category, _ in cells)]
    types = sorted({kind for _, kind in cells})
    table = np.full((len(categories), len(types)), np.nan)
    for (category, kind), successes in cells.items():
        table[categories.index(category), types.index(kind)] = np.mean(successes)
    return categories, types, table
