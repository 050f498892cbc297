"""The rollout collector: a policy acting in pipelined env groups, filling a :class:`RolloutStorage`.

PPO's trainer and the imitation benchmark both collect their rollouts here. The envs (the task's
``split``, episodes drawn at random, SAME_STEP autoreset) are split into groups stepped by a worker
process (:class:`~savibench.envs.pipeline.EnvGroups`): while the worker steps one group, the policy acts
on the next group's newest inputs, so the policy and the env overlap and every action is on-policy.
What reaches the env is the policy's sampled action, then ``behaviour`` (if any: imitation mixes in the
oracle's action, read from the step's labels), then the one STOP override (perfect stopping and the stop
warm-up: STOP on a goal view point). The storage holds the policy's own action and its log-probability,
the prepared inputs, the training labels and the reward; an ended episode's metrics go to ``ended``. An
option agent's env (:mod:`savibench.train.options`) reports the env steps behind each decision, which the
collector counts.

Evaluation is not collected here: it plays a fixed list of episodes through the agent protocol, which
any plugin follows (:func:`savibench.evaluate.run_episodes`); training validates through it too.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from savibench.agents import get_plugin
from savibench.envs.pipeline import EnvGroups, group_slices
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.planning import stop_on_view_points
from savibench.train.distributed import Workers
from savibench.train.options import OptionVectorEnv
from savibench.train.policy import (
    NO_PREVIOUS_ACTION,
    PREVIOUS_ACTION,
    ActorCritic,
    assign_envs,
    fact_tensors,
    join_states,
    policy_inputs,
    select_envs,
)
from savibench.train.rollout import RolloutStorage

EPISODE_METRICS = ("success", "spl", "sna", "dtg", "sws")
ENV_GROUPS = 2  # env groups the rollout alternates between, so the policy and the env overlap

Behaviour = Callable[[np.ndarray, dict[str, np.ndarray]], np.ndarray]  # (policy actions, labels) -> env actions


def task_envs(task: str, split: str, episodes: int | None, keys: tuple[str, ...], sizes: list[int], agent: str,
              preset: str) -> list[BatchedAudioNavEnv]:
    """The vector envs of the env groups, sharing one runtime (built in the env worker); an agent with an
    ``option_controller`` gets option envs driven by its controller."""
    runtime = TaskRuntime(task, split=split, episode_count=episodes)
    controller = getattr(get_plugin(agent).load(), "option_controller", None)
    if controller is None:
        return [BatchedAudioNavEnv(size, runtime=runtime, observation_keys=keys) for size in sizes]
    return [OptionVectorEnv(controller(size, preset), size, runtime=runtime, observation_keys=keys) for size in sizes]


@dataclass(frozen=True)
class EnvSpec:
    """Which envs a collector steps: the task's split, its episode count, the agent and preset (for options)."""

    task: str
    split: str
    episodes: int | None
    agent: str
    preset: str
    observation_keys: tuple[str, ...]  # what the env computes
    num_envs: int


class RolloutCollector:
    """Rollouts of ``policy`` in the envs of ``spec``; see the module docstring."""

    def __init__(self, policy: ActorCritic, spec: EnvSpec, rollout_steps: int, agent_class: type,
                 device: str = "cpu", sampler: torch.Generator | None = None, workers: Workers | None = None,
                 behaviour: Behaviour | None = None):
        self.policy, self.spec, self.rollout_steps, self.device = policy, spec, rollout_steps, device
        self.sampler, self.workers, self.behaviour = sampler, workers or Workers(), behaviour
        self.privileged_keys = tuple(agent_class.privileged_keys)
        self.label_keys = tuple(getattr(agent_class, "label_keys", ()))
        self.input_keys = (*spec.observation_keys, *getattr(agent_class, "option_feature_keys", ()),
                           *((PREVIOUS_ACTION,) if policy.reads_previous_action else ()))
        self.stop_override = bool(getattr(agent_class, "perfect_stopping", False))
        self.env: EnvGroups | None = None
        self.collected = 0
        self.waited = 0.0  # seconds of the current rollout spent waiting for the env worker

    def start(self, seeds: list[int], extra_labels: tuple[str, ...] = ()) -> None:
        """Build the envs, reset group g with ``seeds[g]``, and start a fresh storage (``extra_labels``: facts
        stored beside the agent's own labels, e.g. the oracle's action for imitation)."""
        spec = self.spec
        self.close()
        self.label_keys = tuple(dict.fromkeys((*self.label_keys, *extra_labels)))
        self.groups = group_slices(spec.num_envs, ENV_GROUPS)
        self.env = EnvGroups(functools.partial(task_envs, spec.task, spec.split, spec.episodes, spec.observation_keys,
                                               [group.stop - group.start for group in self.groups], spec.agent,
                                               spec.preset))
        resets = [self.env.reset(g, seeds[g]) for g in range(len(self.groups))]
        self.env.busy_seconds()  # the worker's busy time counts from the first rollout, not its first-use builds
        self.state = self.policy.initial_state(spec.num_envs)
        self._sent = [np.full(g.stop - g.start, NO_PREVIOUS_ACTION) for g in self.groups]
        first = [self._inputs(*reset, self._sent[g]) for g, reset in enumerate(resets)]
        self.storage = RolloutStorage(self.rollout_steps, join_states([f[0] for f in first]), self.state,
                                      join_states([f[1] for f in first]) if self.label_keys else None)
        self.returns = np.zeros(spec.num_envs)
        self.on_view_point = np.concatenate([np.asarray(infos["privileged"]["on_view_point"], dtype=bool)
                                             for _, infos in resets])

    def close(self) -> None:
        """Stop the env worker (if running)."""
        if self.env is not None:
            self.env.close()

    def _inputs(self, observations: dict, infos: dict, previous: np.ndarray
                ) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
        """The policy's prepared inputs and the training labels of one step's observations and infos;
        ``previous`` holds the actions that led to them (for a policy that reads them)."""
        observations = {**observations, PREVIOUS_ACTION: previous}
        privileged = {key: infos["privileged"][key] for key in self.privileged_keys}
        inputs = policy_inputs(observations, privileged, self.input_keys, self.privileged_keys)
        labels = fact_tensors(infos["privileged"], self.label_keys)
        return (self.policy.prepare({key: value.to(self.device) for key, value in inputs.items()}),
                {key: value.to(self.device) for key, value in labels.items()})

    def _act(self, group: int, inputs: dict[str, torch.Tensor], labels: dict[str, torch.Tensor],
             masks: torch.Tensor, stop_override: bool) -> tuple[torch.Tensor, ...]:
        """Sample the actions of one group's envs, send them to the env worker; actions, log-probs, values."""
        envs = self.groups[group]
        actions, log_probs, values, state = self.policy.act(inputs, select_envs(self.state, envs), masks, self.sampler)
        assign_envs(self.state, envs, state)
        env_actions = actions.cpu().numpy()
        if self.behaviour is not None:
            env_actions = self.behaviour(env_actions, {key: value.cpu().numpy() for key, value in labels.items()})
        self._sent[group] = stop_on_view_points(env_actions, self.on_view_point[envs], stop_override)
        self.env.step_async(group, self._sent[group])
        return actions, log_probs, values

    def _received(self, group: int, ended: list[dict]) -> tuple:
        """Collect one group's step from the env worker: its next inputs, labels, masks and rewards; ended
        episodes' metrics are appended to ``ended``, the env steps taken are counted, and the seconds spent
        waiting for the worker's reply (only that: preparing the inputs is the policy's time) are added to
        :attr:`waited`."""
        envs = self.groups[group]
        wait_start = time.perf_counter()
        observations, rewards, terminated, truncated, infos = self.env.step_wait(group)
        self.waited += time.perf_counter() - wait_start
        done = terminated | truncated
        returns = self.returns[envs]
        returns += rewards
        for i in np.nonzero(done)[0]:
            metrics = infos["final_info"]["metrics"]
            ended.append({**{m: float(metrics[m][i]) for m in EPISODE_METRICS}, "reward": float(returns[i])})
            returns[i] = 0.0
        self.on_view_point[envs] = np.asarray(infos["privileged"]["on_view_point"], dtype=bool)
        self.collected += int(np.sum(infos["env_steps"])) if "env_steps" in infos else len(rewards)
        masks = torch.as_tensor(~done, dtype=torch.float32, device=self.device)
        previous = np.where(done, NO_PREVIOUS_ACTION, self._sent[group])
        return (*self._inputs(observations, infos, previous), masks, rewards)

    def collect(self, update: int = 0, stop_override: bool | None = None, timing: dict | None = None) -> list[dict]:
        """Fill the storage (ending early if preempted); the metrics of the episodes that ended in it.
        ``stop_override`` (default: the agent's perfect stopping) STOPs on goal view points. ``timing``
        accumulates ``act_seconds``, ``env_seconds`` (waiting for the worker) and ``env_busy_seconds`` (the
        worker's own time); :attr:`collected` counts the env steps taken."""
        timing = timing if timing is not None else {}
        for name in ("env_seconds", "act_seconds", "env_busy_seconds"):
            timing.setdefault(name, 0.0)
        override = self.stop_override if stop_override is None else stop_override
        ended: list[dict] = []
        self.collected = 0
        started = time.perf_counter()
        threads = torch.get_num_threads()
        torch.set_num_threads(max(1, threads - 1))  # one core is the env worker's during the rollout
        try:
            waited = self._fill(update, override, ended)
        finally:
            torch.set_num_threads(threads)
        self.workers.finish_rollout(update)
        timing["env_seconds"] += waited
        timing["act_seconds"] += time.perf_counter() - started - waited
        timing["env_busy_seconds"] += self.env.busy_seconds()
        return ended

    def _fill(self, update: int, override: bool, ended: list[dict]) -> float:
        """The pipelined steps of one rollout; seconds spent waiting for the env."""
        storage, self.waited = self.storage, 0.0
        inputs, masks = storage.current()
        labels = {key: value[storage.steps] for key, value in storage.labels.items()}
        acted = [self._act(g, select_envs(inputs, envs), select_envs(labels, envs), masks[envs], override)
                 for g, envs in enumerate(self.groups)]
        for step in range(storage.num_steps):
            more = step + 1 < storage.num_steps and not self.workers.should_preempt(update, step + 1, storage.num_steps)
            received, following = [], []
            for group in range(len(self.groups)):
                received.append(self._received(group, ended))
                if more:
                    following.append(self._act(group, *received[-1][:3], override))
            actions, log_probs, values = (torch.cat(part) for part in zip(*acted, strict=True))
            storage.insert(actions, log_probs, values,
                           torch.as_tensor(np.concatenate([r[3] for r in received]), device=self.device),
                           join_states([r[0] for r in received]), torch.cat([r[2] for r in received]),
                           join_states([r[1] for r in received]) if self.label_keys else None)
            acted = following
            if not more:
                break
        return self.waited
