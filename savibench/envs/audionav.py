"""``savibench/SemanticAudioNav-v0``: the semantic audio-visual navigation task as a gymnasium env.

## Description
An agent starts in an unseen home and hears a sound emitted by one object instance (a toilet
flushing, a fireplace crackling) for ``duration`` seconds. It must walk to that instance and STOP
on one of its view points (a node within 1 m of it from which it is seen), usually after the sound has ended.

## Action space
``Discrete(4)``: 0 STOP, 1 MOVE_FORWARD (1 m), 2 TURN_LEFT (90°), 3 TURN_RIGHT (90°).

## Observation space
Dict: ``rgb`` (64, 64, 3) uint8, ``depth`` (64, 64, 1) float32 in [0, 1] over 0-10 m,
``spectrogram`` (65, 26, 2) float32 (left ear in channel 0; zeros once the sound has ended),
``pose`` (4,) = [forward m, rightward m, heading rad (left positive), step count] relative to the
start pose, and ``category`` (21,) one-hot of the target only where the task gives it.

## Rewards
+10 on success, plus the decrease in geodesic distance to the nearest goal view point, minus 0.01
per step. (The official code pays the bonus only on the goal node; here any view point counts, as
in the paper's success metric.)

## Episode end
Terminated on STOP (a success if the agent stands on a view point of the goal instance; another
instance of the category is a failure). Truncated after ``max_steps`` (500) steps.

## Privileged information
``info["privileged"]`` holds what an honest agent must not see: goal position and category, the goal's
offset from the agent in its heading frame (``goal_vector``), the geodesic distance, whether the sound is
on, whether the agent is on a view point, its node and heading, the oracle's next action. When an
episode ends, ``info["metrics"]`` holds its Success, SPL, SNA, DTG, SWS.

## Usage
>>> import gymnasium, savibench.envs                              # doctest: +SKIP
>>> env = gymnasium.make("savibench/SemanticAudioNav-v0", task="unheard")  # doctest: +SKIP
>>> paper = gymnasium.make("savibench/SemanticAudioNav-v0", task="unheard", preset="paper")  # doctest: +SKIP

``preset`` overrides the task file's scene preset (``cpu`` or ``paper``); ``gymnasium.make_vec`` takes the
same keywords and refuses any other with a one-line error.
>>> obs, info = env.reset(seed=0, options={"episode_id": "cpu-test-00-00000"})  # doctest: +SKIP
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np

from savibench.envs.core import NavigationBatch
from savibench.envs.runtime import TaskRuntime
from savibench.envs.spaces import ACTION_SPACE, observation_space
from savibench.errors import SavibenchError
from savibench.planning import bad_action
from savibench.sim.presets import get_preset
from savibench.tasks import load_task


def task_runtime(task: str, split: str | None, sound_bank: str | None, episode_count: int | None,
                 preset: str | None, runtime: TaskRuntime | None) -> TaskRuntime:
    """The env's runtime: ``runtime`` as given, or one for ``task`` with its scene preset replaced by ``preset``."""
    if runtime is not None:
        if preset is not None and preset != runtime.task.preset:
            raise SavibenchError(f"preset={preset!r} cannot override a given runtime's preset "
                                 f"{runtime.task.preset!r}; build the runtime with that preset instead.")
        return runtime
    loaded = load_task(task)
    if preset is not None:
        loaded = replace(loaded, preset=get_preset(preset).name)
    return TaskRuntime(loaded, split, sound_bank=sound_bank, episode_count=episode_count)


def make_batch(runtime: TaskRuntime, num_envs: int, observation_keys: tuple[str, ...] | None = None
               ) -> NavigationBatch:
    """A :class:`NavigationBatch` of ``num_envs`` episodes drawing on ``runtime``.

    ``observation_keys`` (default: the task's) are the observations computed each step; scenes are
    loaded without their views when neither rgb nor depth is among them.
    """
    keys = runtime.task.observations if observation_keys is None else tuple(observation_keys)
    views = "rgb" in keys or "depth" in keys
    if "spectrogram" in keys:
        runtime.audio.make_room_for(num_envs)
    return NavigationBatch(num_envs, lambda scene_id: runtime.scene(scene_id, views=views), runtime.audio,
                           runtime.clip_ids, runtime.task.max_steps, keys, attacker=runtime.attacker())


class SemanticAudioNavEnv(gym.Env):
    """One episode at a time of a savibench task (see the module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, task: str = "unheard", split: str | None = None, sound_bank: str | None = None,
                 runtime: TaskRuntime | None = None, render_mode: str | None = None, episode_count: int | None = None,
                 preset: str | None = None):
        self.runtime = task_runtime(task, split, sound_bank, episode_count, preset, runtime)
        self.batch = make_batch(self.runtime, 1)
        self.action_space = ACTION_SPACE
        self.observation_space = observation_space(self.runtime.task.observations,
                                                   max_steps=self.runtime.task.max_steps)
        if render_mode not in (None, "rgb_array"):
            raise SavibenchError(f"render_mode {render_mode!r} is not supported; use 'rgb_array' or None.")
        self.render_mode = render_mode

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode: ``options["episode_id"]`` names one, else one is drawn with the env's rng."""
        super().reset(seed=seed)
        episode = self.runtime.choose_episode(self.np_random, (options or {}).get("episode_id"))
        self.batch.reset_env(0, episode)
        return self._obs(), self.batch.info(0)

    def step(self, action):
        """Take one action; returns (obs, reward, terminated, truncated, info)."""
        if not self.action_space.contains(np.int64(action) if np.isscalar(action) else action):
            raise bad_action(action)
        rewards, terminated, truncated, infos = self.batch.step(np.array([action]))
        return self._obs(), float(rewards[0]), bool(terminated[0]), bool(truncated[0]), infos[0]

    def _obs(self) -> dict[str, np.ndarray]:
        return {k: v[0] for k, v in self.batch.observations([0]).items()}

    def render(self):
        """The agent's current RGB view (rgb_array mode)."""
        if self.render_mode == "rgb_array":
            s = self.batch.states[0]
            return s.scene.render(s.node, s.heading)[0]
        return None
