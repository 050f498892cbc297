"""The goal estimate an agent carries through silence: SAVi's aggregation f_λ, batched over envs.

A goal descriptor predicts, on each step that sounds, where the goal is (an offset ``L̂`` in metres in the
agent's frame: forward, rightward) and what it is (logits ``Ĉ`` over the categories). f_λ keeps the
estimate in the episode-start frame, where it does not move as the agent does, and re-expresses it in
the agent's frame every step from the ``pose`` observation ([forward, rightward, heading, step] relative
to the start pose, heading in radians, positive to the left)::

    G = p + R(h)·L          (agent frame -> start frame)
    L = R(h)ᵀ·(G − p)       (start frame -> agent frame)
    R(h) = [[cos h, sin h], [−sin h, cos h]]

(turning left by h points the agent's forward axis at (cos h, −sin h) of the start frame, since rightward
is positive). While the sound plays, ``L_t = λ·L̂_t + (1−λ)·f_p(L_{t−1})`` and ``C_t = λ·Ĉ_t + (1−λ)·C_{t−1}``
(logits, not probabilities); while silent, ``L_t = f_p(L_{t−1})`` and ``C_t = C_{t−1}``; before the first
sound, ``L = (10, 10)`` and ``C`` uniform (each 1/21, as SS's ``BeliefPredictor`` fills it). The first
sounding step takes the prediction as it is, as SS does: nothing earlier is averaged in. λ = 1 keeps only
the latest prediction (the diagnostics that are told the true offset use it).
"""

from __future__ import annotations

import numpy as np

from savibench.errors import SavibenchError
from savibench.sim.semantics import CATEGORIES

WEIGHT = 0.5  # λ
UNHEARD_LOCATION = (10.0, 10.0)  # m, the agent-frame estimate before the first sound (SS)


def heading_rotation(headings: np.ndarray) -> np.ndarray:
    """(B,) headings in radians, left positive -> (B, 2, 2) R(h), mapping agent-frame offsets to the
    start frame's (forward, rightward)."""
    cos, sin = np.cos(headings), np.sin(headings)
    return np.stack([np.stack([cos, sin], axis=-1), np.stack([-sin, cos], axis=-1)], axis=-2)


def to_start_frame(offsets: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Agent-frame offsets (B, 2) seen from ``poses`` (B, >=3) -> points (B, 2) in the start frame."""
    poses = np.asarray(poses, dtype=np.float64)
    return poses[:, :2] + np.einsum("bij,bj->bi", heading_rotation(poses[:, 2]), offsets)


def to_agent_frame(points: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Start-frame points (B, 2) -> offsets (B, 2) in the frame of the agents at ``poses`` (B, >=3)."""
    poses = np.asarray(poses, dtype=np.float64)
    return np.einsum("bji,bj->bi", heading_rotation(poses[:, 2]), np.asarray(points) - poses[:, :2])


class GoalEstimate:
    """f_λ for ``num_envs`` env slots: the goal's location (start frame) and category logits per slot.

    Usage, each step, for the slots being stepped::

        estimate.update(env_indices, poses, sounding, predicted_offsets, predicted_logits)
        estimate.locations(env_indices, poses)   # (B, 2) in each agent's current frame

    and ``estimate.reset(i)`` when slot ``i`` starts an episode.
    """

    def __init__(self, num_envs: int = 1, weight: float = WEIGHT, num_categories: int = len(CATEGORIES)):
        if not 0.0 < weight <= 1.0:
            raise SavibenchError(f"the aggregation weight λ must be in (0, 1], got {weight}.")
        self.weight = weight
        self.num_categories = num_categories
        self.goal = np.zeros((0, 2))  # (N, 2) start-frame goal estimate of every slot
        self.logits = np.zeros((0, num_categories))  # (N, C)
        self.heard = np.zeros(0, dtype=bool)  # (N,) whether the slot's episode has sounded yet
        self._grow(num_envs)

    def _grow(self, num_envs: int) -> None:
        extra = num_envs - len(self.heard)
        if extra > 0:
            self.goal = np.concatenate([self.goal, np.zeros((extra, 2))])
            self.logits = np.concatenate([self.logits, np.full((extra, self.num_categories), 1 / self.num_categories)])
            self.heard = np.concatenate([self.heard, np.zeros(extra, dtype=bool)])

    def reset(self, env_index: int) -> None:
        """Forget slot ``env_index``'s estimate: a new episode starts there."""
        self._grow(env_index + 1)
        self.heard[env_index] = False
        self.goal[env_index] = 0.0
        self.logits[env_index] = 1 / self.num_categories

    def update(self, env_indices: list[int], poses: np.ndarray, sounding: np.ndarray,
               offsets: np.ndarray | None = None, logits: np.ndarray | None = None) -> None:
        """Fold one step's predictions into the listed slots' estimates.

        ``poses`` (B, 4) are the ``pose`` observations, ``sounding`` (B,) whether each slot hears its
        target this step; ``offsets`` (B, 2) the predicted agent-frame goal offsets and ``logits`` (B, C)
        the predicted category logits, read on sounding slots only (either may be None when the source
        predicts no such thing: that part then stays as it was).
        """
        env_indices = list(env_indices)
        self._grow(max(env_indices, default=-1) + 1)
        sounding = np.asarray(sounding, dtype=bool).reshape(-1)
        if len(sounding) != len(env_indices) or len(poses) != len(env_indices):
            raise SavibenchError(f"got {len(poses)} poses and {len(sounding)} sounding flags for "
                                 f"{len(env_indices)} env slots.")
        slots = np.asarray(env_indices, dtype=np.int64)[sounding]
        if len(slots) == 0:
            return
        first = ~self.heard[slots]
        keep = np.where(first, 0.0, 1.0 - self.weight)[:, None]  # the first sound is taken as it is
        if offsets is not None:
            measured = to_start_frame(np.asarray(offsets, dtype=np.float64)[sounding], np.asarray(poses)[sounding])
            # averaging in the start frame equals averaging f_p(L_{t-1}) with L̂_t in the agent's frame
            self.goal[slots] = keep * self.goal[slots] + (1.0 - keep) * measured
        if logits is not None:
            self.logits[slots] = keep * self.logits[slots] + (1.0 - keep) * np.asarray(logits)[sounding]
        self.heard[slots] = True

    def locations(self, env_indices: list[int], poses: np.ndarray) -> np.ndarray:
        """(B, 2) the listed slots' goal estimates in their agents' current frames: L_t = f_p(G);
        (10, 10) where nothing has been heard yet."""
        slots = np.asarray(list(env_indices), dtype=np.int64)
        located = to_agent_frame(self.goal[slots], poses)
        return np.where(self.heard[slots, None], located, np.array(UNHEARD_LOCATION))

    def goal_points(self, env_indices: list[int], poses: np.ndarray) -> np.ndarray:
        """(B, 2) the listed slots' goal estimates in the start frame (where (10, 10) in the agent's frame
        lies, for slots that have heard nothing yet)."""
        return to_start_frame(self.locations(env_indices, poses), poses)

    def categories(self, env_indices: list[int]) -> np.ndarray:
        """(B, C) the listed slots' aggregated category logits."""
        return self.logits[np.asarray(list(env_indices), dtype=np.int64)].copy()
