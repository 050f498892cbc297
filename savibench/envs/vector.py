"""A batched ``gymnasium.vector.VectorEnv`` stepping N episodes in one process with numpy.

It is the env's ``vector_entry_point``, so ``gymnasium.make_vec("savibench/SemanticAudioNav-v0",
num_envs=N, vectorization_mode="vector_entry_point", task=..., preset=...)`` returns it; a keyword it does
not know is refused with a one-line error. Autoreset mode is
SAME_STEP: when an episode ends, the returned observation is the next episode's first one and the
ended episode's last observation and info are in ``infos["final_obs"]`` / ``infos["final_info"]``.
For several cores wrap the single env in ``gymnasium.vector.AsyncVectorEnv``.
"""

from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from savibench.envs.audionav import make_batch, task_runtime
from savibench.envs.runtime import TaskRuntime
from savibench.envs.spaces import ACTION_SPACE, observation_space
from savibench.errors import SavibenchError


def stack_infos(infos: list[dict]) -> dict:
    """Per-env info dicts -> gymnasium's vector layout: arrays per key plus a ``_key`` mask of presence.

    Nested dicts are stacked the same way; numbers become numeric arrays where every env has them,
    everything else an object array (what ``VectorEnv._add_info`` builds, in one pass per key).
    """
    keys = list(dict.fromkeys(k for info in infos for k in info))
    stacked: dict = {}
    for key in keys:
        present = np.array([key in info for info in infos])
        values = [info.get(key) for info in infos]
        if all(isinstance(v, dict) for v, p in zip(values, present, strict=True) if p):
            stacked[key] = stack_infos([v if isinstance(v, dict) else {} for v in values])
        elif present.all() and all(isinstance(v, int | float | bool | np.number) for v in values):
            stacked[key] = np.array(values)
        else:
            array = np.empty(len(values), dtype=object)
            array[:] = values
            stacked[key] = array
        stacked[f"_{key}"] = present
    return stacked


class BatchedAudioNavEnv(VectorEnv):
    """N episodes of one task stepped together; episodes are drawn with the env's seeded rng."""

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 8, task: str = "unheard", split: str | None = None,
                 sound_bank: str | None = None, runtime: TaskRuntime | None = None,
                 episode_count: int | None = None, observation_keys: tuple[str, ...] | None = None,
                 preset: str | None = None, **unknown):
        if unknown:
            accepted = "num_envs, task, split, sound_bank, runtime, episode_count, observation_keys, preset"
            raise SavibenchError(f"the vector env takes no keyword {sorted(unknown)[0]!r}; it accepts {accepted}.")
        if num_envs < 1:
            raise SavibenchError(f"num_envs must be at least 1, got {num_envs}.")
        self.runtime = task_runtime(task, split, sound_bank, episode_count, preset, runtime)
        self.num_envs = num_envs
        keys = tuple(observation_keys or self.runtime.task.observations)
        self.runtime.task.require_observations(keys, "the vector env's observation_keys")
        self.batch = make_batch(self.runtime, num_envs, keys)
        self.single_action_space = ACTION_SPACE
        self.single_observation_space = observation_space(keys, max_steps=self.runtime.task.max_steps)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self._rng = np.random.default_rng()

    def _draw(self, i: int) -> None:
        self.batch.reset_env(i, self.runtime.choose_episode(self._rng))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start N episodes (``options["episode_ids"]`` names them, else drawn with the seeded rng)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        ids = (options or {}).get("episode_ids")
        if ids is not None and len(ids) != self.num_envs:
            raise SavibenchError(f"options['episode_ids'] has {len(ids)} ids for {self.num_envs} envs.")
        for i in range(self.num_envs):
            if ids is not None:
                self.batch.reset_env(i, self.runtime.episode(ids[i]))
            else:
                self._draw(i)
        return self.batch.observations(), self.batch.stacked_info()

    def step(self, actions):
        """Step all N episodes; ended ones restart at once (SAME_STEP autoreset)."""
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) or not np.isin(actions, (0, 1, 2, 3)).all():
            raise SavibenchError(f"actions must be {self.num_envs} integers in 0..3, got {actions.tolist()!r}.")
        rewards, terminated, truncated, _ = self.batch.step(actions, with_infos=False)
        ended = np.nonzero(terminated | truncated)[0]
        finals: list[dict] = [{} for _ in range(self.num_envs)]
        if len(ended):
            final_obs = self.batch.observations(list(ended))
            for k, i in enumerate(ended):
                finals[i] = {"final_obs": {key: v[k] for key, v in final_obs.items()},
                             "final_info": self.batch.info(int(i))}
                self._draw(int(i))
        infos = self.batch.stacked_info()
        if len(ended):
            infos.update(stack_infos(finals))
        return self.batch.observations(), rewards, terminated, truncated, infos
