"""The task's state machine for a batch of episodes, shared by the single and the vector env.

One place computes what every env step means: the move, the observations, the reward, termination,
truncation, the privileged facts and the episode's metrics. :class:`NavigationBatch` holds the
state of B episodes in numpy arrays; the gymnasium, vector and PettingZoo envs are thin wrappers.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from savibench.episodes import Episode
from savibench.errors import SavibenchError
from savibench.metrics import EpisodeOutcome, episode_metrics
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT, bad_action, geodesic_actions
from savibench.sim.audio import SPECTROGRAM_SHAPE, AudioRenderer, SoundSource
from savibench.sim.scene import Scene
from savibench.sim.semantics import CATEGORIES, CATEGORY_INDEX
from savibench.sim.types import HEADING_VECTORS, turn_left, turn_right

if TYPE_CHECKING:
    from savibench.envs.attacker import AttackerState

ACTION_NAMES = ("STOP", "MOVE_FORWARD", "TURN_LEFT", "TURN_RIGHT")
SUCCESS_REWARD = 10.0
SLACK_REWARD = -0.01
DISTANCE_REWARD_SCALE = 1.0
DISTRACTOR_HEIGHT = 1.0  # m above the distractor's node


def _heading_frame(delta: np.ndarray, headings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Offsets (B, 3) in the world -> their forward and rightward parts (B,) for agents facing ``headings``."""
    f = HEADING_VECTORS[headings]
    return (delta * f).sum(axis=1), delta[:, 0] * f[:, 1] - delta[:, 1] * f[:, 0]


@dataclass
class EpisodeState:
    """Mutable state of one running episode."""

    episode: Episode
    scene: Scene
    goal_distance: np.ndarray  # (N,) geodesic to the nearest goal view point, per node
    oracle_actions: np.ndarray  # (N, 4) next action on a shortest path, per node and heading
    node: int
    heading: int
    steps: int = 0
    path_length: float = 0.0
    actions: list[int] = field(default_factory=list)
    done: bool = False
    success: bool = False
    attack: AttackerState | None = None  # the sound attacker's current state, on adversarial tasks


class NavigationBatch:
    """B episodes stepped together. ``load_scene(scene_id)`` and ``clip(sound_id, kind)`` are injected.

    An optional ``attacker(state, previous) -> AttackerState`` (:mod:`savibench.envs.attacker`) is
    called at reset and after every step; its sound is mixed into what the agent hears.
    """

    def __init__(self, num_envs: int, load_scene, audio: AudioRenderer, clip_ids, max_steps: int,
                 observation_keys: tuple[str, ...], attacker: Callable | None = None):
        self.num_envs = num_envs
        self.load_scene = load_scene
        self.audio = audio
        self.clip_ids = clip_ids  # (episode) -> (target clip id, distractor clip id or None)
        self.max_steps = max_steps
        self.observation_keys = observation_keys
        self.attacker = attacker
        self.states: list[EpisodeState | None] = [None] * num_envs

    # --- episode control -------------------------------------------------------------------
    def reset_env(self, i: int, episode: Episode) -> None:
        """Start ``episode`` in env ``i``."""
        scene = self.load_scene(episode.scene_id)
        if not 0 <= episode.start_node < scene.num_nodes:
            raise SavibenchError(f"episode {episode.episode_id}: start node {episode.start_node} is not in "
                                 f"scene {scene.scene_id} (0..{scene.num_nodes - 1}); the episode file is stale.")
        distance = scene.distances[:, list(episode.view_points)].min(axis=1)
        self.states[i] = EpisodeState(episode, scene, distance, geodesic_actions(scene, distance),
                                      episode.start_node, episode.start_heading)
        if self.attacker is not None:
            self.states[i].attack = self.attacker(self.states[i], None)

    def step(self, actions: np.ndarray, envs: list[int] | None = None, with_infos: bool = True
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Apply one action per env (all envs, or those listed in ``envs``, in that order).

        Returns rewards, terminated, truncated and per-env infos (empty unless ``with_infos``),
        aligned with the actions.
        """
        envs = list(range(self.num_envs)) if envs is None else list(envs)
        actions = np.asarray(actions).reshape(-1)
        if actions.shape[0] != len(envs):
            raise SavibenchError(f"got {actions.shape[0]} actions for {len(envs)} envs.")
        rewards = np.zeros(len(envs), dtype=np.float32)
        terminated = np.zeros(len(envs), dtype=bool)
        truncated = np.zeros(len(envs), dtype=bool)
        infos = []
        for k, (i, action) in enumerate(zip(envs, actions, strict=True)):
            s = self.states[i]
            if s is None or s.done:
                raise SavibenchError(f"env {i} has no running episode; reset it before stepping.")
            rewards[k], terminated[k], truncated[k] = self._step_one(s, int(action))
            if self.attacker is not None:
                s.attack = self.attacker(s, s.attack)
            if with_infos:
                infos.append(self.info(i))
        return rewards, terminated, truncated, infos

    def _step_one(self, s: EpisodeState, action: int) -> tuple[float, bool, bool]:
        if action not in (STOP, MOVE_FORWARD, TURN_LEFT, TURN_RIGHT):
            raise bad_action(action)
        before = float(s.goal_distance[s.node])
        s.actions.append(action)
        s.steps += 1
        if action == MOVE_FORWARD:
            target = s.scene.forward(s.node, s.heading)
            s.path_length += float(target != s.node)
            s.node = target
        elif action == TURN_LEFT:
            s.heading = turn_left(s.heading)
        elif action == TURN_RIGHT:
            s.heading = turn_right(s.heading)
        reward = SLACK_REWARD + DISTANCE_REWARD_SCALE * (before - float(s.goal_distance[s.node]))
        terminated = action == STOP
        if terminated:
            s.success = s.node in s.episode.view_points
            reward += SUCCESS_REWARD * s.success
        truncated = not terminated and s.steps >= self.max_steps
        s.done = terminated or truncated
        return reward, terminated, truncated

    # --- observations ------------------------------------------------------------------------
    def sound_on(self, s: EpisodeState) -> bool:
        """Whether the target still sounds: silent once the step count exceeds the duration."""
        return s.steps <= s.episode.duration

    def observations(self, envs: list[int] | None = None) -> dict[str, np.ndarray]:
        """Batched observations of the given envs (all by default), in the task's keys."""
        envs = list(range(self.num_envs)) if envs is None else envs
        states = [self.states[i] for i in envs]
        obs: dict[str, np.ndarray] = {}
        if "rgb" in self.observation_keys:
            obs["rgb"] = np.stack([s.scene.views_rgb[s.node, s.heading] for s in states])
        if "depth" in self.observation_keys:
            depth = np.stack([s.scene.views_depth[s.node, s.heading] for s in states])
            obs["depth"] = depth[..., None].astype(np.float32) / 65535.0  # as Scene.render
        if "spectrogram" in self.observation_keys:
            obs["spectrogram"] = self._spectrograms(states)
        if "pose" in self.observation_keys:
            obs["pose"] = self._poses(states)
        if "category" in self.observation_keys:
            onehot = np.zeros((len(states), len(CATEGORIES)), dtype=np.float32)
            onehot[np.arange(len(states)), [CATEGORY_INDEX[s.episode.object_category] for s in states]] = 1.0
            obs["category"] = onehot
        return obs

    def _sources(self, s: EpisodeState) -> list[SoundSource]:
        if not self.sound_on(s):
            return []
        target, distractor = self.clip_ids(s.episode)
        window = s.episode.offset + s.steps
        sources = [SoundSource(target, window % self.audio.n_windows(target),
                               (s.scene.scene_id, tuple(s.episode.goal_position), s.node, s.heading))]
        if distractor is not None:
            node = s.episode.distractor_position_index
            x, y, _ = s.scene.node_positions[node]
            sources.append(SoundSource(distractor, window % self.audio.n_windows(distractor),
                                       (s.scene.scene_id, (float(x), float(y), DISTRACTOR_HEIGHT), s.node, s.heading)))
        attack = s.attack
        if attack is not None and attack.gain > 0:  # the gain rides in the RIR key; the runtime scales the RIR
            sources.append(SoundSource(attack.clip_id, attack.window_index % self.audio.n_windows(attack.clip_id),
                                       (s.scene.scene_id, attack.position, s.node, s.heading, attack.gain)))
        return sources

    def _spectrograms(self, states: list[EpisodeState]) -> np.ndarray:
        out = np.zeros((len(states), *SPECTROGRAM_SHAPE), dtype=np.float32)
        batch = [self._sources(s) for s in states]
        sounding = [k for k, sources in enumerate(batch) if sources]
        if sounding:
            out[sounding] = self.audio.render([batch[k] for k in sounding])
        return out

    @staticmethod
    def _poses(states: list[EpisodeState]) -> np.ndarray:
        """(B, 4) [forward, rightward, heading (rad, left positive), step count] relative to each start pose."""
        delta = np.stack([s.scene.node_positions[s.node] - s.scene.node_positions[s.episode.start_node]
                          for s in states])
        start_heading = np.array([s.episode.start_heading for s in states])
        heading = np.array([s.heading for s in states])
        forward, rightward = _heading_frame(delta, start_heading)
        turn = ((heading - start_heading + 2) % 4 - 2) * np.pi / 2
        return np.stack([forward, rightward, turn, [s.steps for s in states]], axis=1).astype(np.float32)

    # --- facts for evaluators and privileged agents --------------------------------------------
    @staticmethod
    def _goal_vectors(states: list[EpisodeState]) -> np.ndarray:
        """(B, 3) float32: each goal object's position from its agent, [forward, rightward, straight-line
        distance] in metres, in the agent's heading frame (habitat's PointGoal with GPS and compass)."""
        delta = (np.array([s.episode.goal_position for s in states], dtype=np.float64)
                 - np.stack([s.scene.node_positions[s.node] for s in states]))
        forward, rightward = _heading_frame(delta, np.array([s.heading for s in states]))
        return np.stack([forward, rightward, np.hypot(delta[:, 0], delta[:, 1])], axis=1).astype(np.float32)

    def info(self, i: int) -> dict:
        """Per-env info: privileged facts, and the episode's metrics once it has ended."""
        s = self.states[i]
        e = s.episode
        info = {"episode_id": e.episode_id, "scene_id": e.scene_id, "privileged": {
            "goal_position": np.asarray(e.goal_position, dtype=np.float32),
            "goal_vector": self._goal_vectors([s])[0],
            "category": CATEGORY_INDEX[e.object_category],
            "geodesic_distance": float(s.goal_distance[s.node]),
            "sound_on": self.sound_on(s), "on_view_point": s.node in e.view_points,
            "node": s.node, "heading": s.heading,
            "oracle_action": int(s.oracle_actions[s.node, s.heading]),
        }}
        if s.done:
            info["metrics"] = episode_metrics(self.outcome(i))
            info["actions"] = list(s.actions)
        return info

    def stacked_info(self) -> dict:
        """The infos of all envs, none of whose episodes has ended, in gymnasium's vector layout: what
        :func:`savibench.envs.vector.stack_infos` makes of ``[info(i) for i in range(B)]``, built in one pass.

        It spells the privileged facts out again, per key over the batch, on purpose: building
        :meth:`info`'s dict per env and stacking it costs the vector env 5% (10,330 -> 9,800 steps/s on
        the unheard mix). ``test_vector_infos_match_the_single_env_infos_stacked`` keeps the two equal."""
        states = self.states
        if any(s.done for s in states):
            raise SavibenchError("stacked_info covers running episodes only; use info(i) for ended ones.")
        present = np.ones(len(states), dtype=bool)

        def objects(values: list) -> np.ndarray:
            array = np.empty(len(values), dtype=object)
            array[:] = values
            return array

        privileged = {
            "goal_position": objects([np.asarray(s.episode.goal_position, dtype=np.float32) for s in states]),
            "goal_vector": objects(list(self._goal_vectors(states))),
            "category": np.array([CATEGORY_INDEX[s.episode.object_category] for s in states]),
            "geodesic_distance": np.array([float(s.goal_distance[s.node]) for s in states]),
            "sound_on": np.array([s.steps <= s.episode.duration for s in states]),
            "on_view_point": np.array([s.node in s.episode.view_points for s in states]),
            "node": np.array([s.node for s in states]), "heading": np.array([s.heading for s in states]),
            "oracle_action": np.array([int(s.oracle_actions[s.node, s.heading]) for s in states]),
        }
        info = {"episode_id": objects([s.episode.episode_id for s in states]),
                "scene_id": objects([s.episode.scene_id for s in states]), "privileged": privileged}
        for part in (privileged, info):
            part.update({f"_{key}": present.copy() for key in list(part)})
        return info

    def outcome(self, i: int) -> EpisodeOutcome:
        """The ended episode's facts for :mod:`savibench.metrics`."""
        s = self.states[i]
        return EpisodeOutcome(
            episode_id=s.episode.episode_id, scene_id=s.episode.scene_id, success=bool(s.success),
            geodesic_start=float(s.episode.geodesic_distance), path_length=s.path_length,
            final_distance=float(s.goal_distance[s.node]), num_actions=len(s.actions),
            optimal_actions=s.episode.num_action, steps=s.steps, sound_duration=float(s.episode.duration),
            ended_silent=s.steps > s.episode.duration)
