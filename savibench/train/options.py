"""Multi-step options: a policy decides, a controller turns the decision into env actions for several steps.

AV-WaN's policy picks a waypoint; a planner walks towards it for up to 10 env steps. For training, the
option runs inside the env: :class:`OptionVectorEnv` is a vector env whose ``step`` takes one *decision*
per env, lets the agent's :class:`OptionController` act until each env's option ends (on arrival, on an
unreachable target, after ``max_env_steps`` env steps, or with the episode), and returns the observation at
the next decision, the reward *summed* over the option's env steps and, in ``infos["env_steps"]``, how
many env steps each env took. PPO then stores decision steps only, while the trainer counts env steps for
budgets and curves. Envs whose option ended wait for the others; an ended episode restarts at once
(SAME_STEP autoreset, as :class:`~savibench.envs.vector.BatchedAudioNavEnv`), and its controller slot is reset.

The controller is the agent's own (its map and planner read only the agent's observations); at evaluation
the agent runs the same controller inside its ``act``, one env step at a time.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from savibench.envs.vector import BatchedAudioNavEnv, stack_infos


class OptionController(Protocol):
    """What an option agent gives the env: per-slot options over a batch of ``num_envs`` envs."""

    max_env_steps: int  # an option ends after this many env steps at the latest

    def reset(self, env: int) -> None:
        """A new episode starts in slot ``env``: clear its map and option."""

    def begin(self, envs: list[int], decisions: np.ndarray, observations: dict[str, np.ndarray]) -> None:
        """Start the options ``decisions`` (one per listed env) at these observations."""

    def next_actions(self, envs: list[int], observations: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """For the listed envs (their option still running) at these observations: the env action of each, and
        whether its option has ended before acting (arrived, unreachable): those envs are not stepped."""

    def features(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Extra policy inputs at a decision (e.g. map crops), for all envs, batched (N, ...)."""


class OptionVectorEnv(BatchedAudioNavEnv):
    """A batched env stepped one option per env at a time (see the module docstring)."""

    def __init__(self, controller: OptionController, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.controller = controller

    def _observe(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {**observations, **self.controller.features(observations)}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start N episodes; the observation includes the controller's features."""
        observations, infos = super().reset(seed=seed, options=options)
        for i in range(self.num_envs):
            self.controller.reset(i)
        return self._observe(observations), infos

    def step(self, actions):
        """Run one option per env (``actions`` are decisions); rewards are summed over each option."""
        decisions = np.asarray(actions).reshape(-1)
        everyone = list(range(self.num_envs))
        self.controller.begin(everyone, decisions, self.batch.observations())
        rewards = np.zeros(self.num_envs, dtype=np.float32)
        env_steps = np.zeros(self.num_envs, dtype=np.int64)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        finals: list[dict] = [{} for _ in everyone]
        running = everyone
        for _ in range(self.controller.max_env_steps):
            env_actions, ended = self.controller.next_actions(running, self.batch.observations(running))
            acting = [env for env, stop in zip(running, ended, strict=True) if not stop]
            if not acting:
                break
            chosen = np.asarray(env_actions)[~np.asarray(ended, dtype=bool)]
            step_rewards, step_terminated, step_truncated, _ = self.batch.step(chosen, acting, with_infos=False)
            rewards[acting] += step_rewards
            env_steps[acting] += 1
            terminated[acting], truncated[acting] = step_terminated, step_truncated
            running = [env for env, done in zip(acting, step_terminated | step_truncated, strict=True) if not done]
            for env in set(acting) - set(running):
                finals[env] = {"final_obs": {key: value[0] for key, value in self.batch.observations([env]).items()},
                               "final_info": self.batch.info(env)}
                self._draw(env)
                self.controller.reset(env)
            if not running:
                break
        infos = self.batch.stacked_info()
        if any(finals):
            infos.update(stack_infos(finals))
        infos["env_steps"] = env_steps
        return self._observe(self.batch.observations()), rewards, terminated, truncated, infos
