"""Oracle: follows the shortest path to the nearest goal view point and stops there.

Privileged (it reads ``oracle_action`` from ``info["privileged"]``, the evaluator's next step on a
geodesic shortest path): an upper bound, marked as privileged on every leaderboard.
"""

from __future__ import annotations

import numpy as np


class OracleAgent:
    """Shortest path with the true goal."""

    name = "oracle"
    version = "1.0"
    observation_keys: tuple[str, ...] = ()
    privileged_keys: tuple[str, ...] = ("oracle_action",)
    trains = False
    default_checkpoint = None

    def __init__(self, checkpoint: str | None = None):
        pass

    def begin_episode(self, env_index: int, seed: int) -> None:
        """Nothing to remember between episodes."""

    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        """The privileged shortest-path action of each listed slot."""
        return np.array([p["oracle_action"] for p in privileged], dtype=np.int64)
