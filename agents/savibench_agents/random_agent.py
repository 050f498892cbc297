"""Random: uniform over MOVE_FORWARD, TURN_LEFT and TURN_RIGHT; never stops by itself.

As in the paper, it is evaluated with the evaluator's perfect stopping (``--perfect-stopping``),
which issues STOP for it on a goal view point; without it, it only ends by truncation.
"""

from __future__ import annotations

import numpy as np


class RandomAgent:
    """Uniform random movement, seeded per episode."""

    name = "random"
    version = "1.0"
    observation_keys: tuple[str, ...] = ()
    privileged_keys: tuple[str, ...] = ()
    trains = False
    default_checkpoint = None

    def __init__(self, checkpoint: str | None = None):
        self._rngs: dict[int, np.random.Generator] = {}

    def begin_episode(self, env_index: int, seed: int) -> None:
        """Seed the slot's generator for its new episode."""
        self._rngs[env_index] = np.random.default_rng(seed)

    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        """One uniform action in {1, 2, 3} for each listed slot."""
        return np.array([self._rngs[i].integers(1, 4) for i in env_indices], dtype=np.int64)
