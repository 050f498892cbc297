"""Semantic audio-visual navigation against a sound attacker, as a PettingZoo ``ParallelEnv``.

## Description
Two agents share one episode of a savibench task (``adversarial`` by default). The
``"navigator"`` is the agent of :class:`~savibench.envs.audionav.SemanticAudioNavEnv`: same
observations, actions, rewards and episode end, stepped by the same
:class:`~savibench.envs.core.NavigationBatch`. The ``"attacker"`` is a sound source that walks the
navigation grid and plays distractor sounds of the task's distractor split at a gain within a
budget (:mod:`savibench.envs.attacker`); it sounds only while the target sounds. On a task with a
scripted attacker, this learned one takes its place.

## Action spaces
- navigator: ``Discrete(4)``: 0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT.
- attacker: ``MultiDiscrete([5, n_distractors, n_gains])``: a move (0 STAY, 1 FORWARD,
  2 TURN_LEFT, 3 TURN_RIGHT, 4 BACKWARD), which distractor sound to play (index into
  ``env.distractors``) and a gain level (``env.gain_levels``, 0 to 2x the target's level). A gain
  above what the budget allows (mean gain per step at most 1x the target's level) is cut down.

## Observation spaces
- navigator: the gymnasium env's Dict (``rgb``, ``depth``, ``spectrogram``, ``pose``, ...).
- attacker: ``Box`` (8,) float32: its own x, y (m, scene frame) and heading (rad, 0 = +x, left
  positive), the navigator's forward and rightward offset (m) and heading (rad) relative to the
  attacker's pose, the budget saved so far and the step count.

## Rewards
Zero-sum: the navigator gets the gymnasium env's reward, the attacker its negative.

## Episode end
Both agents terminate when the navigator STOPs and are truncated after ``max_steps``; then
``env.agents`` is empty.

## Infos
Both agents get the navigator's info (``privileged`` block, and ``metrics`` once the episode has
ended) plus ``attack``: the attacker's node, heading, distractor, gain, spent and saved budget.

## Usage
>>> from savibench.envs.adversarial import parallel_env          # doctest: +SKIP
>>> env = parallel_env(task="adversarial")                          # doctest: +SKIP
>>> observations, infos = env.reset(seed=0)                         # doctest: +SKIP
>>> actions = {agent: env.action_space(agent).sample() for agent in env.agents}  # doctest: +SKIP
>>> observations, rewards, terminations, truncations, infos = env.step(actions)  # doctest: +SKIP
"""

from __future__ import annotations

import copy

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from savibench.envs.attacker import GAIN_BUDGET, MOVE_NAMES, AttackerState, CommandedAttacker
from savibench.envs.audionav import make_batch
from savibench.envs.core import EpisodeState
from savibench.envs.runtime import TaskRuntime
from savibench.envs.spaces import ACTION_SPACE, observation_space
from savibench.errors import SavibenchError
from savibench.planning import bad_action
from savibench.sim.types import HEADING_VECTORS

NAVIGATOR, ATTACKER = "navigator", "attacker"


def _angle(heading: int) -> float:
    """Heading index -> angle in (-pi, pi], 0 facing +x, left positive."""
    return ((heading + 2) % 4 - 2) * np.pi / 2


class AdversarialAudioNavEnv(ParallelEnv):
    """A navigator and a sound attacker in one episode (see the module docstring)."""

    metadata = {"name": "savibench_adversarial_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, task: str = "adversarial", split: str | None = None, sound_bank: str | None = None,
                 runtime: TaskRuntime | None = None, render_mode: str | None = None,
                 episode_count: int | None = None, gain_levels: int = 5, budget: float = GAIN_BUDGET):
        self.runtime = runtime or TaskRuntime(task, split, sound_bank=sound_bank, episode_count=episode_count)
        self.distractors = self.runtime.distractor_types()
        if not self.distractors:
            raise SavibenchError(f"task {self.runtime.task.name!r} has no distractor sounds for the attacker; use a "
                                 "task with distractors, e.g. 'adversarial'.")
        if render_mode not in (None, "rgb_array"):
            raise SavibenchError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None.")
        self.render_mode = render_mode
        self.attacker = CommandedAttacker(self.distractors, self.runtime.distractor_clip, budget=budget,
                                          gain_levels=gain_levels)
        self.gain_levels = self.attacker.gain_levels
        self.batch = make_batch(self.runtime, 1)
        self.batch.attacker = self.attacker
        self.possible_agents = [NAVIGATOR, ATTACKER]
        self.agents: list[str] = []
        max_steps = self.runtime.task.max_steps
        self._observation_spaces = {
            NAVIGATOR: observation_space(self.runtime.task.observations, max_steps=max_steps),
            ATTACKER: spaces.Box(np.array([-1e3, -1e3, -np.pi, -1e3, -1e3, -np.pi, 0, 0], np.float32),
                                 np.array([1e3, 1e3, np.pi, 1e3, 1e3, np.pi, budget * (max_steps + 1), max_steps],
                                          np.float32), dtype=np.float32),
        }
        self._action_spaces = {
            NAVIGATOR: copy.deepcopy(ACTION_SPACE),  # an own copy: seeding it must not seed other envs' spaces
            ATTACKER: spaces.MultiDiscrete([len(MOVE_NAMES), len(self.distractors), gain_levels]),
        }
        self._rng = np.random.default_rng()

    def observation_space(self, agent: str) -> spaces.Space:
        """The observation space of ``agent`` (the same object on every call)."""
        return self._observation_spaces[self._known(agent)]

    def action_space(self, agent: str) -> spaces.Space:
        """The action space of ``agent`` (the same object on every call)."""
        return self._action_spaces[self._known(agent)]

    def _known(self, agent: str) -> str:
        if agent not in self.possible_agents:
            raise SavibenchError(f"unknown agent {agent!r}; agents are {NAVIGATOR!r} and {ATTACKER!r}.")
        return agent

    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``options["episode_id"]`` names one, else one is drawn with the seeded rng."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        episode = self.runtime.choose_episode(self._rng, (options or {}).get("episode_id"))
        self.batch.reset_env(0, episode)
        self.agents = list(self.possible_agents)
        return self._observations(), self._infos(self.batch.info(0))

    def step(self, actions: dict):
        """One joint step; returns observations, rewards, terminations, truncations, infos per agent."""
        if not self.agents:
            raise SavibenchError("the episode has ended; call reset() before step().")
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise SavibenchError(f"no action for agent {missing[0]!r}; step() needs one for each of {self.agents}.")
        command = np.asarray(actions[ATTACKER]).reshape(-1)
        if not self._action_spaces[ATTACKER].contains(command.astype(np.int64)):
            raise SavibenchError(f"attacker action {command.tolist()!r} is out of range; it is [move 0..4, distractor "
                                 f"0..{len(self.distractors) - 1}, gain level 0..{len(self.gain_levels) - 1}].")
        navigation = actions[NAVIGATOR]
        if not ACTION_SPACE.contains(np.int64(navigation) if np.isscalar(navigation) else navigation):
            raise bad_action(navigation, "navigator action")
        self.attacker.command = tuple(int(v) for v in command)
        rewards, terminated, truncated, step_infos = self.batch.step(np.array([navigation]))
        reward, ended = float(rewards[0]), bool(terminated[0] or truncated[0])
        observations, infos = self._observations(), self._infos(step_infos[0])
        terminations = dict.fromkeys(self.agents, bool(terminated[0]))
        truncations = dict.fromkeys(self.agents, bool(truncated[0]))
        if ended:
            self.agents = []
        return observations, {NAVIGATOR: reward, ATTACKER: -reward}, terminations, truncations, infos

    def _observations(self) -> dict[str, object]:
        navigator = {key: value[0] for key, value in self.batch.observations([0]).items()}
        return {NAVIGATOR: navigator, ATTACKER: self._attacker_observation(self.batch.states[0])}

    @staticmethod
    def _attacker_observation(s: EpisodeState) -> np.ndarray:
        attack: AttackerState = s.attack
        here = s.scene.node_positions[attack.node]
        facing = HEADING_VECTORS[attack.heading]
        right = np.array([facing[1], -facing[0], 0.0])
        offset = s.scene.node_positions[s.node] - here
        return np.array([here[0], here[1], _angle(attack.heading), offset @ facing, offset @ right,
                         _angle(s.heading - attack.heading), attack.budget_left, s.steps], dtype=np.float32)

    def _infos(self, navigator_info: dict) -> dict[str, dict]:
        attack: AttackerState = self.batch.states[0].attack
        facts = {"node": attack.node, "heading": attack.heading, "distractor": attack.distractor,
                 "gain": attack.gain, "spent": attack.spent, "budget_left": attack.budget_left}
        return {agent: {**navigator_info, "attack": dict(facts)} for agent in self.possible_agents}

    def render(self):
        """The navigator's current RGB view (rgb_array mode)."""
        if self.render_mode == "rgb_array":
            s = self.batch.states[0]
            return s.scene.render(s.node, s.heading)[0]
        return None

    def close(self) -> None:
        """Nothing to release: scenes and caches belong to the runtime."""


def parallel_env(**kwargs) -> AdversarialAudioNavEnv:
    """The adversarial env as a PettingZoo ``ParallelEnv`` (keyword arguments of :class:`AdversarialAudioNavEnv`)."""
    return AdversarialAudioNavEnv(**kwargs)
