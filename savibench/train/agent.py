"""The inference side every learned agent plugin shares: a trained policy acting in batched env slots.

A learned agent subclasses :class:`LearnedAgent`, sets the Agent protocol's attributes and
implements ``build_policy(preset, observation_keys)``; the training extension of the protocol (see
:mod:`savibench.agents`) is then complete. Actions are *sampled* from the policy, as habitat's
evaluation does, with one ``torch.Generator`` per env slot seeded in ``begin_episode``: an episode's
actions depend only on its seed, never on which episodes share the batch (up to float rounding of
batched matrix products, which can move a sample only when its uniform draw falls within ~1e-7 of
a probability boundary).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from savibench.errors import SavibenchError
from savibench.train.checkpoint import load_checkpoint, stage_steps
from savibench.train.policy import (
    NO_PREVIOUS_ACTION,
    PREVIOUS_ACTION,
    ActorCritic,
    join_states,
    policy_inputs,
    policy_options,
)


def shipped_weights(package: str, filename: str) -> str | None:
    """Path of weights shipped inside an agent distribution (``package/weights/filename``), or None if absent."""
    path = resources.files(package) / "weights" / filename
    return str(path) if path.is_file() else None


class LearnedAgent(ABC):
    """An agent whose policy is an :class:`~savibench.train.policy.ActorCritic` trained by ``savibench train``.

    ``label_keys`` names training-only labels (privileged facts its auxiliary losses read in training,
    e.g. ``goal_vector``); they never reach ``act``, and evaluation refuses an agent that also lists one
    in ``privileged_keys``."""

    name: str
    version: str
    observation_keys: tuple[str, ...]
    privileged_keys: tuple[str, ...] = ()
    label_keys: tuple[str, ...] = ()
    trains = True
    default_checkpoint: str | None = None
    perfect_stopping = False  # trained (and meant to be evaluated) with the evaluator's perfect stopping
    # Observations the policy also reads when its training task gives them (e.g. the distractor
    # task's target category); a policy is built for, and then needs, the keys it was trained with.
    optional_observation_keys: tuple[str, ...] = ()

    @classmethod
    @abstractmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None) -> ActorCritic:
        """A freshly initialised policy with training preset ``preset``'s network sizes, reading
        ``observation_keys`` (default: the declared ``observation_keys``)."""

    @classmethod
    def observation_keys_for(cls, task_observations: tuple[str, ...]) -> tuple[str, ...]:
        """The keys a policy trained on a task with ``task_observations`` reads."""
        return (*cls.observation_keys, *(k for k in cls.optional_observation_keys if k in task_observations))

    @classmethod
    def from_policy(cls, policy: ActorCritic, training_steps: int | None = None,
                    observation_keys: tuple[str, ...] | None = None) -> LearnedAgent:
        """An agent acting with an in-memory ``policy`` (validation during training)."""
        agent = cls(policy=policy, training_steps=training_steps)
        agent.observation_keys = tuple(observation_keys or cls.observation_keys)
        return agent

    def __init__(self, checkpoint: str | None = None, policy: ActorCritic | None = None,
                 training_steps: int | None = None):
        self.budget = {"training_steps": training_steps}
        if policy is None:
            policy, self.budget = self._load(checkpoint or self.default_checkpoint)
        self.policy = policy
        self.training_steps = self.budget["training_steps"]
        self._state: dict[int, dict[str, torch.Tensor]] = {}
        self._previous: dict[int, int] = {}
        self._generators: dict[int, torch.Generator] = {}

    def _load(self, checkpoint: str | None) -> tuple[ActorCritic, dict]:
        if checkpoint is None:
            raise SavibenchError(f"agent {self.name!r} has no shipped checkpoint; train one with `savibench train "
                                 f"--agent {self.name} --task TASK --out RUN_DIR` and pass --checkpoint "
                                 "RUN_DIR/best.pt.")
        payload = load_checkpoint(checkpoint, agent=self.name)
        self.observation_keys = tuple(payload.get("observation_keys") or type(self).observation_keys)
        config = payload.get("config") or {}
        # The pretrained category predictor's weights are in the checkpoint: its path is not needed again.
        policy = self.build_policy(payload["preset"], self.observation_keys,
                                   **policy_options(config.get("memory_size"), config.get("ablation")))
        try:
            policy.load_state_dict(payload["policy"])
        except (RuntimeError, KeyError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SavibenchError(f"checkpoint {str(Path(checkpoint))!r} does not fit agent {self.name!r} "
                                 f"{self.version} ({first}); pass a checkpoint trained with this version.") from None
        stages = list(payload.get("stages") or [])
        steps = stage_steps(payload)
        budget = {"training_steps": sum(steps),
                  "training_task": payload.get("task"),
                  "training_preset": payload.get("preset"), "training_seed": config.get("seed"),
                  "training_wall_seconds": round(float(payload.get("wall_seconds", 0.0))
                                                 + sum(float(stage.get("wall_seconds", 0.0)) for stage in stages), 1),
                  "training_workers": payload.get("world_size"),
                  "training_stop_warmup": int(config.get("stop_warmup") or 0)}
        if stages:  # a later stage: its budget counts every stage's env steps
            budget["training_stage_steps"] = steps
            budget["training_frozen"] = list(config.get("freeze") or [])
        if config.get("ablation"):
            budget["training_ablation"] = config["ablation"]
        if payload.get("label_keys"):
            budget["training_labels"] = list(payload["label_keys"])
        return policy.eval(), budget

    def begin_episode(self, env_index: int, seed: int) -> None:
        """Clear slot ``env_index``'s memory and seed its action sampling for a new episode."""
        self._state[env_index] = self.policy.initial_state(1)
        self._previous[env_index] = NO_PREVIOUS_ACTION
        self._generators[env_index] = torch.Generator().manual_seed(seed)

    @torch.inference_mode()
    def act(self, env_indices: list[int], observations: dict[str, np.ndarray], privileged: list[dict]) -> np.ndarray:
        """One sampled action per listed slot, from one batched forward pass of the policy."""
        facts = {key: np.array([p[key] for p in privileged]) for key in self.privileged_keys}
        device = self.policy.device
        keys = self.observation_keys
        if self.policy.reads_previous_action:
            observations = {**observations, PREVIOUS_ACTION: np.array([self._previous[i] for i in env_indices])}
            keys = (*keys, PREVIOUS_ACTION)
        inputs = self.policy.prepare({key: value.to(device) for key, value in policy_inputs(
            observations, facts, keys, self.privileged_keys).items()})
        state = join_states([self._state[i] for i in env_indices])
        output = self.policy.step(inputs, state, torch.ones(len(env_indices), device=device))
        probabilities = torch.softmax(output.logits, dim=-1).cpu()
        actions = np.empty(len(env_indices), dtype=np.int64)
        for k, slot in enumerate(env_indices):
            actions[k] = torch.multinomial(probabilities[k], 1, generator=self._generators[slot]).item()
            self._state[slot] = {key: value[k : k + 1] for key, value in output.state.items()}
            self._previous[slot] = int(actions[k])
        return actions
