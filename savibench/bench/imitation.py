"""Benchmark of what a learning agent's network can take from its observations: imitating the oracle.

A diagnostic ceiling for reinforcement learning at the same budget. The agent's freshly built
policy is trained with supervision on the train split, DAgger style: each step is labelled with
the oracle's action (the privileged fewest-actions move, STOP on a goal view point), and the envs
follow the oracle or, with probability ``mix`` (ramped up from 0 over the first ``ramp`` updates),
the policy's own sampled action, so that it also learns to recover from its own mistakes. Every
rollout is fitted with cross-entropy over whole recurrent sequences. Afterwards it reports, on the
val split, the policy's own navigation (Success, SPL, DTG, sampling its actions as an evaluated
agent does) and its agreement with the oracle on sounding and on silent steps, overall and where
the oracle turns (LEFT or RIGHT, the decision the sound's direction should settle).

If the network cannot even copy the oracle from its observations, PPO at the same budget has
little chance: look at the observations (``savibench bench cues``) before the optimiser.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savibench.agents import get_plugin
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.planning import TURN_LEFT
from savibench.train.policy import policy_inputs
from savibench.train.trainer import CPU_PPO

EPOCHS = 2  # passes over each rollout
MAX_GRAD_NORM = 1.0


class _Imitation:
    """The envs, the policy and the rollout state of one imitation run."""

    def __init__(self, agent: str, task: str, preset: str, num_envs: int, split: str, episodes: int | None,
                 seed: int):
        self.agent_class = get_plugin(agent).load()
        if not getattr(self.agent_class, "trains", False):
            raise SavibenchError(f"agent {agent!r} does not train; choose a learning agent, e.g. chen.")
        self.keys = tuple(self.agent_class.observation_keys)
        torch.manual_seed(seed)
        self.policy = self.agent_class.build_policy(preset, self.keys)
        runtime = TaskRuntime(task, split=split, episode_count=episodes)
        self.env = BatchedAudioNavEnv(num_envs, runtime=runtime, observation_keys=self.keys)
        self.observations, self.infos = self.env.reset(seed=seed)
        self.hidden = self.policy.initial_state(num_envs)
        self.masks = torch.zeros(num_envs)
        self.rng = np.random.default_rng(seed)
        self.sampler = torch.Generator().manual_seed(seed)

    def rollout(self, steps: int, mix: float) -> tuple[dict, torch.Tensor, torch.Tensor, torch.Tensor, list]:
        """``steps`` steps; the inputs (T, N, ...), starting state, masks (T, N), oracle labels (T, N) and,
        per step, (policy's most likely action, oracle action, target sounding) arrays."""
        start = self.hidden.clone()
        inputs: dict[str, list] = {key: [] for key in self.keys}
        masks, labels, agreement = [], [], []
        for _ in range(steps):
            current = policy_inputs(self.observations, {}, self.keys, ())
            for key in self.keys:
                inputs[key].append(current[key])
            oracle = np.asarray(self.infos["privileged"]["oracle_action"])
            masks.append(self.masks)
            labels.append(torch.as_tensor(oracle))
            with torch.no_grad():
                logits, _, self.hidden = self.policy({k: v.unsqueeze(0) for k, v in current.items()}, self.hidden,
                                                     self.masks.unsqueeze(0))
            own = torch.multinomial(torch.softmax(logits[0], -1), 1, generator=self.sampler).squeeze(1).numpy()
            agreement.append((logits[0].argmax(-1).numpy(), oracle,
                              np.asarray(self.infos["privileged"]["sound_on"], dtype=bool)))
            actions = np.where(self.rng.random(len(oracle)) < mix, own, oracle)
            self.observations, _, terminated, truncated, self.infos = self.env.step(actions)
            self.masks = torch.as_tensor(~(terminated | truncated), dtype=torch.float32)
        return ({key: torch.stack(value) for key, value in inputs.items()}, start, torch.stack(masks),
                torch.stack(labels), agreement)


def _agreement(records: list) -> dict:
    """Agreement of the policy's most likely action with the oracle, on sounding and silent steps."""
    predicted, oracle, sounding = (np.concatenate(parts) for parts in zip(*records, strict=True))
    out = {}
    for name, chosen in (("sounding", sounding), ("silent", ~sounding)):
        turns = chosen & (oracle >= TURN_LEFT)
        out[name] = {"steps": int(chosen.sum()),
                     "accuracy": float(np.mean(predicted[chosen] == oracle[chosen])) if chosen.any() else None,
                     "majority": float(max(np.mean(oracle[chosen] == a) for a in range(4))) if chosen.any() else None,
                     "turn_accuracy": float(np.mean(predicted[turns] == oracle[turns])) if turns.any() else None}
    return out


def run_imitation_bench(agent: str = "chen", task: str = "unheard", preset: str = "cpu", steps: int = 200_000,
                        num_envs: int = 16, mix: float = 0.5, ramp: int = 200, episodes: int | None = None,
                        val_episodes: int = 100, seed: int = 0) -> dict:
    """Imitate the oracle for ``steps`` env steps; the val figures described in the module docstring."""
    run = _Imitation(agent, task, preset, num_envs, "train", episodes, seed)
    optimizer = torch.optim.Adam(run.policy.parameters(), lr=CPU_PPO.lr, eps=CPU_PPO.adam_eps)
    rollout_steps = CPU_PPO.rollout_steps
    updates = max(1, steps // (rollout_steps * num_envs))
    losses = []
    for update in range(1, updates + 1):
        inputs, start, masks, labels, _ = run.rollout(rollout_steps, mix * min(1.0, update / ramp))
        for _ in range(EPOCHS):
            logits, _, _ = run.policy(inputs, start, masks)
            loss = nn.functional.cross_entropy(logits.flatten(0, 1), labels.flatten())
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(run.policy.parameters(), MAX_GRAD_NORM)
            optimizer.step()
        losses.append(float(loss.detach()))
    run.env.close()
    trained_steps = updates * rollout_steps * num_envs
    val = _Imitation(agent, task, preset, num_envs, "val", val_episodes, seed + 1)
    val.policy.load_state_dict(run.policy.state_dict())
    agreement = _agreement(val.rollout(rollout_steps * 4, mix)[4])
    val.env.close()
    records: list[dict] = []
    learner = run.agent_class.from_policy(run.policy, training_steps=trained_steps, observation_keys=run.keys)
    runtime = TaskRuntime(task, split="val", episode_count=val_episodes)
    run_episodes(learner, runtime, runtime.episodes, seed, False, num_envs, records.append)
    return {"agent": agent, "task": task, "preset": preset, "steps": trained_steps, "updates": updates,
            "final_loss": float(np.mean(losses[-10:])), "agreement": agreement, "val_episodes": len(records),
            **{name: float(np.mean([r[name] for r in records])) for name in ("success", "spl", "dtg")}}
