"""Planner agents: a goal estimate carried by f_λ, the agent's own map from depth, and a shortest-path
planner over its pose lattice. No learning, no navigation graph: Gan et al. is this agent with a learned
location predictor as its location source.

Each step, for every env slot:

1. the *location source* says where the goal is, as an offset (forward, rightward) in metres in the
   agent's frame, and whether the target sounds this step (:data:`LocationSource`);
2. :class:`savibench.goal_estimate.GoalEstimate` (f_λ) folds that into the estimate kept in the
   episode-start frame, which the pose carries through silence;
3. :class:`savibench.mapping.Navigator` adds the depth view to the occupancy map, notices a FORWARD
   that did not move (that move is never planned again), snaps the estimate to the nearest lattice node
   the map lets it reach (unexplored counts as free) and replans a shortest path there;
4. the agent takes the path's first action, and STOPs once it stands on that goal node.

*The stopping rule* (the sources give none for Gan et al.): STOP when standing on the node the estimate
snaps to. That node is where the planner is walking to, so the rule never stops at a node the path merely
passes and needs no distance threshold of its own; when the estimate lies inside furniture or beyond a wall,
the node it snaps to moves, as the map fills in, to the nearest one the agent can stand on. The alternative
is an option of the constructor: ``stop_radius`` also STOPs as soon as the estimate is within that many
metres (e.g. 1 m, the task's view-point radius; the centre of a large object may never come that
close, so the goal-node rule still applies). Known limit: what the map takes for an obstacle is one (an
object drawn across a doorway walls the agent in), and it then STOPs on the nearest node it can reach.

Two *diagnostics* come registered, both privileged (they read the evaluator's ``goal_vector``, the goal
object's true offset) and both bounds from above for Gan et al., not leaderboard agents:

- ``planner-goal``: told the true offset every step (λ = 1: the latest is kept);
- ``planner-sounding``: told it only on steps where the target sounds (``sound_on``), carried through the
  silence by f_λ with λ = 0.5: the geometric counterpart of ``pointgoal-sounding``. With an exact offset and
  an exact pose, f_λ carries the goal without loss, so this walks exactly as ``planner-goal`` does: the gap
  between ``pointgoal`` and ``pointgoal-sounding`` is what silence costs a learner that carries the goal in
  its memory, not a limit that geometry shares.

    savibench eval --task unheard --agent planner-goal --episodes 200 --out results-planner-goal.json

A location source is any callable ``(env_indices, observations, privileged) -> (offsets (B, 2),
sounding (B,))``; pass one to the constructor (``PlannerAgent(location_source=predict)``) or set it on a
subclass, with the observation and privileged keys it reads.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from savibench.errors import SavibenchError
from savibench.goal_estimate import GoalEstimate
from savibench.mapping import Navigator
from savibench.planning import STOP

LocationSource = Callable[[list[int], dict[str, np.ndarray], list[dict]], tuple[np.ndarray, np.ndarray]]


def true_goal_every_step(env_indices: list[int], observations: dict[str, np.ndarray],
                         privileged: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The privileged true goal offset, heard on every step."""
    offsets = np.array([p["goal_vector"][:2] for p in privileged], dtype=np.float64).reshape(-1, 2)
    return offsets, np.ones(len(offsets), dtype=bool)


def true_goal_while_sounding(env_indices: list[int], observations: dict[str, np.ndarray],
                             privileged: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The privileged true goal offset, heard only while the target sounds."""
    offsets, _ = true_goal_every_step(env_indices, observations, privileged)
    return offsets, np.array([bool(p["sound_on"]) for p in privileged], dtype=bool)


class PlannerAgent:
    """Goal estimate (f_λ) -> own map -> shortest path; STOP on the goal node. Told the true goal every step."""

    name = "planner-goal"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("depth", "pose")
    privileged_keys: tuple[str, ...] = ("goal_vector",)
    trains = False
    default_checkpoint = None
    location_source: LocationSource = staticmethod(true_goal_every_step)
    weight = 1.0  # f_λ's λ: the true offset needs no averaging

    def __init__(self, checkpoint: str | None = None, location_source: LocationSource | None = None,
                 stop_radius: float | None = None):
        if checkpoint is not None:
            raise SavibenchError(f"agent {self.name!r} has no weights; run it without --checkpoint.")
        if stop_radius is not None and stop_radius < 0:
            raise SavibenchError(f"stop_radius is in metres and cannot be negative, got {stop_radius}.")
        if location_source is not None:
            self.location_source = location_source
        self.stop_radius = stop_radius
        self.estimate = GoalEstimate(weight=self.weight)
        self.navigators: dict[int, Navigator] = {}

    def begin_episode(self, env_index: int, seed: int) -> None:
        """A new episode in slot ``env_index``: a blank map, no collisions, nothing heard (it is deterministic)."""
        self.navigators[env_index] = Navigator()
        self.estimate.reset(env_index)

    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        """One action per listed slot: the first step of the planned path, or STOP at the goal."""
        poses = np.asarray(observations["pose"], dtype=np.float64)
        offsets, sounding = self.location_source(env_indices, observations, privileged)
        self.estimate.update(env_indices, poses, sounding, offsets)
        goals = self.estimate.goal_points(env_indices, poses)
        actions = np.array([self.navigators[i].step(observations["depth"][k], poses[k], goals[k]).action
                            for k, i in enumerate(env_indices)], dtype=np.int64)
        if self.stop_radius is not None:
            near = np.hypot(*self.estimate.locations(env_indices, poses).T) <= self.stop_radius
            actions[near] = STOP
        return actions


class SoundingPlannerAgent(PlannerAgent):
    """The planner told the true goal only while the target sounds, carried through silence by f_λ (λ = 0.5)."""

    name = "planner-sounding"
    privileged_keys: tuple[str, ...] = ("goal_vector", "sound_on")
    location_source: LocationSource = staticmethod(true_goal_while_sounding)
    weight = 0.5
