"""Benchmark of what a learning agent's network can take from its observations: imitating the oracle.

A diagnostic ceiling for reinforcement learning at the same budget. The agent's freshly built
policy is trained with supervision on the train split, DAgger style: each step is labelled with
the oracle's action (the privileged fewest-actions move, STOP on a goal view point), and the envs
follow the oracle or, with probability ``mix`` (ramped up from 0 over the first ``ramp`` updates),
the policy's own sampled action, so that it also learns to recover from its own mistakes. Every
rollout is fitted with cross-entropy over whole recurrent sequences. Afterwards it reports, on the
val split, the policy's own navigation (Success, SPL, DTG, sampling its actions as an evaluated
agent does) and its agreement with the oracle on sounding and on silent steps, overall and where
the oracle turns (LEFT or RIGHT, the decision the sound's direction should settle), measured on
val trajectories that mix the oracle's and the policy's actions as training did.

If the network cannot even copy the oracle from its observations, PPO at the same budget has
little chance: look at the observations (``savibench bench cues``) before the optimiser.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.planning import TURN_LEFT
from savibench.tasks import load_task
from savibench.train.collector import EnvSpec, RolloutCollector
from savibench.train.trainer import CPU_PPO, trainable_agent

EPOCHS = 2  # passes over each rollout
MAX_GRAD_NORM = 1.0


class _Imitation:
    """The policy, its rollout collector and the oracle mixing of one imitation run.

    The policy is built for the observations the trainer would give it on ``task`` (the agent's
    ``observation_keys_for``) and reads its declared privileged facts. Rollouts come from the trainer's
    collector (:class:`~savibench.train.collector.RolloutCollector`), storing the oracle's action, the
    sounding flag and the view-point flag as labels; its behaviour hook sends the oracle's action to the env,
    or with probability ``mix`` the policy's own. An agent evaluated with perfect stopping is stopped on goal
    view points, and those forced steps are left out of the loss (``rollout``'s ``learn`` mask), as its policy
    has no STOP to learn.
    """

    LABELS = ("oracle_action", "sound_on", "on_view_point")

    def __init__(self, agent: str, task: str, preset: str, num_envs: int, split: str, episodes: int | None,
                 seed: int, rollout_steps: int):
        spec = load_task(task)
        self.agent_class, self.keys = trainable_agent(agent, spec)  # before the runtime builds any episodes
        self.perfect_stopping = bool(getattr(self.agent_class, "perfect_stopping", False))
        torch.manual_seed(seed)
        self.policy = self.agent_class.build_policy(preset, self.keys)
        self.rng = np.random.default_rng(seed)
        self.mix = 0.0
        envs = EnvSpec(task, split, episodes, agent, preset, self.keys, num_envs)
        self.collector = RolloutCollector(self.policy, envs, rollout_steps, self.agent_class,
                                          sampler=torch.Generator().manual_seed(seed), behaviour=self._behaviour)
        self.collector.start([seed, seed + 1], extra_labels=self.LABELS)

    def _behaviour(self, own: np.ndarray, labels: dict[str, np.ndarray]) -> np.ndarray:
        oracle = labels["oracle_action"]
        return np.where(self.rng.random(len(oracle)) < self.mix, own, oracle)

    def rollout(self, mix: float) -> dict:
        """One rollout, as ``inputs`` (T, N, ...), ``start`` state, ``masks`` (T, N), oracle ``labels`` (T, N),
        ``learn`` (T, N, False where perfect stopping forced the STOP) and ``agreement``: per step, (policy's
        most likely action, oracle action, target sounding) arrays over the learnt steps."""
        self.mix = mix
        with torch.no_grad():
            self.collector.collect()
        storage = self.collector.storage
        steps = storage.steps
        labels = {key: value[:steps] for key, value in storage.labels.items()}
        forced = labels["on_view_point"].bool() & self.perfect_stopping
        rollout = {"inputs": {key: value[:steps].clone() for key, value in storage.inputs.items()},
                   "start": {key: value.clone() for key, value in storage.initial_state.items()},
                   "masks": storage.masks[:steps].clone(), "labels": labels["oracle_action"].long(), "learn": ~forced}
        with torch.no_grad():  # the same parameters as while acting, so the same most likely actions
            predicted = self.policy(rollout["inputs"], rollout["start"], rollout["masks"]).logits.argmax(-1)
        rollout["agreement"] = [(predicted[t][~forced[t]].numpy(), rollout["labels"][t][~forced[t]].numpy(),
                                 labels["sound_on"][t][~forced[t]].bool().numpy()) for t in range(steps)]
        storage.next_rollout(self.collector.state)
        return rollout

    def close(self) -> None:
        self.collector.close()


def imitation_loss(policy: nn.Module, rollout: dict) -> torch.Tensor:
    """Cross-entropy of the policy's actions against the oracle's, over a rollout's learnable steps."""
    logits = policy(rollout["inputs"], rollout["start"], rollout["masks"]).logits
    learn = rollout["learn"].flatten()
    return nn.functional.cross_entropy(logits.flatten(0, 1)[learn], rollout["labels"].flatten()[learn])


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
    """Imitate the oracle for ``steps`` env steps; the val figures described in the module docstring.

    ``mix`` is the share of the policy's own actions, reached after ``ramp`` updates (linearly from 0);
    the val agreement is measured on trajectories with the same ``mix``.
    """
    if steps < 1 or num_envs < 1 or val_episodes < 1 or not 0.0 <= mix <= 1.0 or ramp < 1:
        raise SavibenchError(f"imitation needs steps, envs, val episodes and ramp of at least 1 and mix in [0, 1]; "
                             f"got steps {steps}, envs {num_envs}, val episodes {val_episodes}, ramp {ramp}, "
                             f"mix {mix}.")
    rollout_steps = CPU_PPO.rollout_steps
    run = _Imitation(agent, task, preset, num_envs, "train", episodes, seed, rollout_steps)
    optimizer = torch.optim.Adam(run.policy.parameters(), lr=CPU_PPO.lr, eps=CPU_PPO.adam_eps)
    updates = max(1, steps // (rollout_steps * num_envs))
    losses = []
    for update in range(1, updates + 1):
        rollout = run.rollout(mix * min(1.0, update / ramp))
        for _ in range(EPOCHS):
            loss = imitation_loss(run.policy, rollout)
            optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(run.policy.parameters(), MAX_GRAD_NORM)
            optimizer.step()
        losses.append(float(loss.detach()))
    run.close()
    trained_steps = updates * rollout_steps * num_envs
    val = _Imitation(agent, task, preset, num_envs, "val", val_episodes, seed + 1, rollout_steps * 4)
    val.policy.load_state_dict(run.policy.state_dict())
    agreement = _agreement(val.rollout(mix)["agreement"])
    val.close()
    records: list[dict] = []
    learner = run.agent_class.from_policy(run.policy, training_steps=trained_steps, observation_keys=run.keys)
    runtime = TaskRuntime(task, split="val", episode_count=val_episodes)
    run_episodes(learner, runtime, runtime.episodes, seed, run.perfect_stopping, num_envs, records.append)
    return {"agent": agent, "task": task, "preset": preset, "steps": trained_steps, "updates": updates,
            "mix": mix, "reached_mix": mix * min(1.0, updates / ramp), "perfect_stopping": run.perfect_stopping,
            "final_loss": float(np.mean(losses[-10:])), "agreement": agreement, "val_episodes": len(records),
            **{name: float(np.mean([r[name] for r in records])) for name in ("success", "spl", "dtg")}}
