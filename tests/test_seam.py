"""The learning stack's seam for the agents beyond CNN + GRU: memory policies, training-only labels,
auxiliary losses and their gradients, two-stage training, and multi-step options.

Small agents written for the purpose, not the real SAVi or AV-WaN.
"""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from savibench_agents.chen import ChenAgent
from test_train import STEPS_PER_UPDATE, small_config
from torch import nn

from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT
from savibench.train import collector as collector_module
from savibench.train import trainer as trainer_module
from savibench.train.memory import empty_memory, memory_windows
from savibench.train.options import OptionVectorEnv
from savibench.train.policy import ActorCritic, PolicyOutput, RecurrentActorCritic, RolloutObjective
from savibench.train.ppo import PPO, PPOConfig
from savibench.train.rollout import RolloutStorage
from savibench.train.trainer import Trainer

# --- a memory policy on a task that needs memory ----------------------------------------------------------
CUE_EPISODE = 4  # steps per episode; the cue is shown at step 0 and rewarded at step 3


class CueTask:
    """N envs; a +-1 cue at an episode's first step says which of 2 actions its last step is rewarded for."""

    def __init__(self, num_envs: int, seed: int):
        self.rng = np.random.default_rng(seed)
        self.num_envs = num_envs
        self.t = np.zeros(num_envs, dtype=int)
        self.cue = self.rng.integers(0, 2, num_envs)

    def observations(self) -> torch.Tensor:
        shown = np.where(self.t == 0, 2.0 * self.cue - 1.0, 0.0)
        return torch.tensor(np.stack([shown, (self.t == CUE_EPISODE - 1) * 1.0, np.ones(self.num_envs)], 1),
                            dtype=torch.float32)

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        last = self.t == CUE_EPISODE - 1
        rewards = np.where(last, (actions == self.cue) * 1.0, 0.0)
        self.t = np.where(last, 0, self.t + 1)
        self.cue = np.where(last, self.rng.integers(0, 2, self.num_envs), self.cue)
        return rewards, last


class WindowPolicy(ActorCritic):
    """Embeds each step, pools the valid elements of its memory window (size 1: the current step only)."""

    def __init__(self, size: int):
        super().__init__()
        self.size = size
        self.embed = nn.Linear(3, 16)
        self.head = nn.Sequential(nn.Linear(32, 32), nn.Tanh())
        self.actor, self.critic = nn.Linear(32, 2), nn.Linear(32, 1)

    def initial_state(self, num_envs: int) -> dict:
        return empty_memory(num_envs, self.size, 16)

    def forward(self, inputs, state, masks) -> PolicyOutput:
        elements = torch.tanh(self.embed(inputs["obs"]))
        windows, valid, state = memory_windows(state, elements, masks)
        pooled = (windows * valid.unsqueeze(-1)).sum(2) / valid.sum(2, keepdim=True).clamp_min(1)
        features = self.head(torch.cat([elements, pooled], -1))
        return PolicyOutput(self.actor(features), self.critic(features).squeeze(-1), state, {})


def last_step_reward(size: int, updates: int = 40) -> float:
    """Mean reward of the rewarded steps over the last 10 updates of PPO on the cue task (one thread: the
    networks are tiny, and threads only contend)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _train_on_cues(size, updates)
    finally:
        torch.set_num_threads(threads)


def _train_on_cues(size: int, updates: int) -> float:
    torch.manual_seed(0)
    policy, task, rng = WindowPolicy(size), CueTask(32, 0), np.random.default_rng(0)
    ppo = PPO(policy, PPOConfig(rollout_steps=8, epochs=4, lr=3e-3, entropy_coef=0.01, max_grad_norm=0.5))
    state, masks = policy.initial_state(32), torch.zeros(32)
    storage = RolloutStorage(8, {"obs": task.observations()}, state)
    storage.masks[0] = masks
    rewarded = []
    for _ in range(updates):
        for _ in range(8):
            inputs, masks = storage.current()
            actions, log_probs, values, state = policy.act(inputs, state, masks)
            rewards, ended = task.step(actions.numpy())
            rewarded.extend(rewards[ended])
            storage.insert(actions, log_probs, values, torch.tensor(rewards, dtype=torch.float32),
                           {"obs": task.observations()}, torch.tensor(~ended, dtype=torch.float32))
        inputs, masks = storage.current()
        storage.compute_returns(policy.value(inputs, state, masks), 0.99, 0.95)
        ppo.update(storage, rng)
        storage.next_rollout(state)
    return float(np.mean(rewarded[-10 * 2 * 32 :]))  # 2 rewarded steps per env per update


def test_a_memory_policy_solves_a_task_that_needs_memory_where_a_memoryless_one_cannot():
    assert last_step_reward(size=CUE_EPISODE) > 0.9
    assert last_step_reward(size=1) < 0.7  # it cannot see the cue at the rewarded step: 0.5 at best


def test_the_memory_window_holds_the_last_steps_of_the_current_episode_only():
    state = empty_memory(2, 3, 1)
    elements = torch.arange(1.0, 6.0).view(5, 1, 1).repeat(1, 2, 1)
    elements[:, 1] += 10
    masks = torch.tensor([[0, 0], [1, 1], [1, 0], [1, 1], [1, 1]], dtype=torch.float32)  # env 1 restarts at 2
    windows, valid, after = memory_windows(state, elements, masks)
    held = [[windows[t, n, valid[t, n], 0].tolist() for n in range(2)] for t in range(5)]
    assert held == [[[1], [11]], [[1, 2], [11, 12]], [[1, 2, 3], [13]], [[2, 3, 4], [13, 14]],
                    [[3, 4, 5], [13, 14, 15]]]
    windows, valid, _ = memory_windows(after, elements[:2] + 100, torch.ones(2, 2))  # continues across calls
    assert windows[1, 1, valid[1, 1], 0].tolist() == [15, 111, 112]


# --- training-only labels, auxiliary losses, parameter groups ---------------------------------------------
class GoalHeadPolicy(RecurrentActorCritic):
    """chen's network plus a head that regresses the goal vector label from the GRU output (detached)."""

    def __init__(self, base: RecurrentActorCritic):
        super().__init__(base.encoder, base.hidden_size)
        self.goal_head = nn.Linear(base.hidden_size, 3)

    def forward(self, inputs, state, masks) -> PolicyOutput:
        steps, num_envs = masks.shape
        features = self.encoder({key: value.flatten(0, 1) for key, value in inputs.items()})
        outputs, hidden = self.state_encoder(features.view(steps, num_envs, -1), state["hidden"], masks)
        return PolicyOutput(self.actor(outputs), self.critic(outputs).squeeze(-1), {"hidden": hidden},
                            {"goal": self.goal_head(outputs.detach())})

    def auxiliary_losses(self, output, batch) -> dict:
        return {"goal_mse": ((output.aux["goal"] - batch.labels["goal_vector"]) ** 2).mean()}

    def parameter_groups(self, lr: float) -> list[dict]:
        head = set(self.goal_head.parameters())
        return [{"params": [p for p in self.parameters() if p not in head], "lr": lr},
                {"params": list(head), "lr": 1e-2}]


class LabelledChen(ChenAgent):
    name = "labelled-chen"
    label_keys = ("goal_vector",)

    @classmethod
    def build_policy(cls, preset, observation_keys=None):
        return GoalHeadPolicy(ChenAgent.build_policy(preset, observation_keys))


class PeekingChen(LabelledChen):
    name = "peeking-chen"
    privileged_keys = ("goal_vector",)


class ObjectivePolicy(GoalHeadPolicy):
    """The goal head trained on each rollout by its own optimiser (as SAVi's on-policy location predictor)."""

    def auxiliary_losses(self, output, batch) -> dict:
        return {}

    def parameter_groups(self, lr: float) -> list[dict]:
        head = set(self.goal_head.parameters())
        return [{"params": [p for p in self.parameters() if p not in head], "lr": lr}]

    def rollout_objectives(self) -> list[RolloutObjective]:
        def goal_mse(policy, batch):
            return ((policy(batch.inputs, batch.state, batch.masks).aux["goal"] - batch.labels["goal_vector"]) ** 2
                    ).mean()

        return [RolloutObjective("goal_mse", list(self.goal_head.parameters()), goal_mse, lr=1e-2, epochs=3)]


class ObjectiveChen(LabelledChen):
    name = "objective-chen"

    @classmethod
    def build_policy(cls, preset, observation_keys=None):
        return ObjectivePolicy(ChenAgent.build_policy(preset, observation_keys))


@pytest.fixture
def toy_plugins(monkeypatch):
    """Register the toy agents for the trainer (the env worker is forked, so it sees them too)."""
    real = trainer_module.get_plugin
    toys = {agent.name: agent for agent in (LabelledChen, PeekingChen, ObjectiveChen)}
    for module in (trainer_module, collector_module):
        monkeypatch.setattr(module, "get_plugin",
                            lambda name: SimpleNamespace(load=lambda: toys[name]) if name in toys else real(name))


def test_labels_train_the_auxiliary_loss_and_never_reach_the_policy(toy_plugins, tmp_path):
    trainer = Trainer(small_config("labelled-chen", updates=2), tmp_path)
    trainer.run()
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert all(r["auxiliary_losses"] == ["goal_mse"] and np.isfinite(r["goal_mse"]) for r in records)
    assert "goal_vector" not in trainer.storage.inputs and trainer.storage.labels.keys() == {"goal_vector"}
    assert json.loads((tmp_path / "run.json").read_text())["label_keys"] == ["goal_vector"]
    assert torch.load(tmp_path / "checkpoint.pt", weights_only=True)["label_keys"] == ["goal_vector"]
    assert [group["lr"] for group in trainer.ppo.optimizer.param_groups] == [2.5e-4, 1e-2]

    trainer.start_envs()
    trainer.collect_rollout()
    trainer.env.close()
    (batch,) = trainer.storage.minibatches(1, np.random.default_rng(0))
    policy = copy.deepcopy(trainer.policy)
    policy.zero_grad()
    policy.auxiliary_losses(policy(batch.inputs, batch.state, batch.masks), batch)["goal_mse"].backward()
    assert policy.goal_head.weight.grad.abs().sum() > 0
    assert all(p.grad is None or not p.grad.any() for name, p in policy.named_parameters()
               if not name.startswith("goal_head"))  # declared detached: nothing leaks into the network
    ppo = PPO(policy, PPOConfig(rollout_steps=16, epochs=20))

    def goal_mse() -> float:
        with torch.no_grad():
            return float(policy.auxiliary_losses(policy(batch.inputs, batch.state, batch.masks), batch)["goal_mse"])

    before = goal_mse()
    ppo.update(trainer.storage, np.random.default_rng(0))
    after = goal_mse()
    assert after < 0.8 * before  # the auxiliary loss falls (35 -> 20 here)


def test_an_agent_reading_its_label_when_acting_is_refused_and_one_without_it_evaluates(toy_plugins, tmp_path):
    with pytest.raises(SavibenchError, match="label"):
        Trainer(small_config("peeking-chen"), tmp_path)
    runtime = TaskRuntime("unheard", split="train", episode_count=1)
    seen: list = []

    class Listener:
        name, observation_keys, privileged_keys, label_keys = "listener", ("spectrogram",), (), ("goal_vector",)

        def begin_episode(self, env_index, seed):
            pass

        def act(self, env_indices, observations, privileged):
            seen.extend(privileged)
            return np.full(len(env_indices), STOP)

    records: list = []
    run_episodes(Listener(), runtime, runtime.episodes, 0, False, 1, records.append)
    assert len(records) == 1 and seen == [{}]  # the label is withheld at act time
    peeking = Listener()
    peeking.privileged_keys = ("goal_vector",)
    with pytest.raises(SavibenchError, match="training label 'goal_vector'"):
        run_episodes(peeking, runtime, runtime.episodes, 0, False, 1, records.append)


def test_a_rollout_objective_trains_its_part_with_its_own_optimiser_and_resumes(toy_plugins, tmp_path):
    trainer = Trainer(small_config("objective-chen", updates=2), tmp_path)
    head = {name: value.clone() for name, value in trainer.policy.goal_head.state_dict().items()}
    trainer.run()
    records = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert all(np.isfinite(r["goal_mse"]) for r in records)
    assert not any(torch.equal(value, trainer.policy.goal_head.state_dict()[name]) for name, value in head.items())
    ppo_parameters = {id(p) for group in trainer.ppo.optimizer.param_groups for p in group["params"]}
    assert not ppo_parameters & {id(p) for p in trainer.policy.goal_head.parameters()}
    trainer.start_envs()
    trainer.collect_rollout()
    trainer.env.close()
    objective = trainer.ppo.objectives[0]
    (batch,) = trainer.storage.minibatches(1, np.random.default_rng(0))
    with torch.no_grad():
        before = float(objective.loss(trainer.policy, batch))
    trainer.ppo.update(trainer.storage, np.random.default_rng(0))
    with torch.no_grad():
        assert float(objective.loss(trainer.policy, batch)) < before  # its own steps reduce it on this rollout
    saved = torch.load(tmp_path / "checkpoint.pt", weights_only=True)
    assert saved["objective_optimizers"]["goal_mse"]["state"]  # Adam's moments, restored on resume
    resumed = Trainer(small_config("objective-chen", updates=3), tmp_path, resume=True)
    moments = resumed.ppo.objectives[0].optimizer.state_dict()["state"]
    assert torch.equal(moments[0]["exp_avg"], saved["objective_optimizers"]["goal_mse"]["state"][0]["exp_avg"])


# --- two stages -----------------------------------------------------------------------------------------------
def test_a_second_stage_starts_from_the_first_freezes_and_reinitialises_what_it_names(tmp_path):
    first = Trainer(small_config(updates=1), tmp_path / "stage1")
    first.run()
    stage1 = torch.load(tmp_path / "stage1" / "checkpoint.pt", weights_only=True)["policy"]
    config = small_config(updates=2, init_from=str(tmp_path / "stage1" / "checkpoint.pt"),
                          freeze=("encoder.visual",), reinit=("state_encoder",))
    second = Trainer(config, tmp_path / "stage2")
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)  # the run's seed builds the same fresh weights
        fresh = ChenAgent.build_policy("cpu").state_dict()
    assert not torch.equal(fresh["state_encoder.gru.weight_hh_l0"], stage1["state_encoder.gru.weight_hh_l0"])
    start = {name: value.clone() for name, value in second.policy.state_dict().items()}
    for name, value in start.items():
        expected = fresh[name] if name.startswith("state_encoder.") else stage1[name]
        assert torch.equal(value, expected), name
    assert all(not p.requires_grad for p in second.policy.encoder.visual.parameters())
    assert all(p.requires_grad for name, p in second.policy.named_parameters() if not name.startswith("encoder.visual"))
    second.run()
    end = second.policy.state_dict()
    changed = {name for name in end if not torch.equal(end[name], start[name])}
    assert changed and not any(name.startswith("encoder.visual.") for name in changed)
    assert any(name.startswith("encoder.audio.") for name in changed)
    agent = ChenAgent(checkpoint=str(tmp_path / "stage2" / "checkpoint.pt"))
    assert agent.budget["training_steps"] == 3 * STEPS_PER_UPDATE  # both stages count
    assert agent.budget["training_stage_steps"] == [STEPS_PER_UPDATE, 2 * STEPS_PER_UPDATE]
    assert agent.budget["training_frozen"] == ["encoder.visual"]


def test_bad_stage_input_is_refused_in_one_line(tmp_path):
    objectgoal = Trainer(small_config("objectgoal", updates=1), tmp_path / "og")
    objectgoal.run()
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(b"not a checkpoint")
    chen = Trainer(small_config(updates=1), tmp_path / "chen")
    chen.run()
    other_preset = torch.load(tmp_path / "chen" / "checkpoint.pt", weights_only=True)
    other_preset["preset"] = "paper"
    torch.save(other_preset, tmp_path / "paper.pt")
    cases = [({"init_from": str(tmp_path / "missing.pt")}, "does not exist"),
             ({"init_from": str(corrupt)}, "cannot be read"),
             ({"init_from": str(tmp_path / "og" / "checkpoint.pt")}, "trained for agent 'objectgoal'"),
             ({"init_from": str(tmp_path / "paper.pt")}, "preset 'paper', not 'cpu'"),
             ({"freeze": ("encoder.smell",)}, "'encoder.smell' is not a part .* encoder.visual"),
             ({"reinit": ("actor",)}, "only applies with --init-from")]
    for overrides, message in cases:
        run_dir = tmp_path / f"bad-{len(list(tmp_path.iterdir()))}"
        with pytest.raises(SavibenchError, match=message) as error:
            Trainer(small_config(**overrides), run_dir)
        assert "\n" not in str(error.value)
        assert not (run_dir / "checkpoint.pt").exists() and not (run_dir / "run.json").exists()
    command = ["train", "--agent", "chen", "--out", str(tmp_path / "cli"), "--freeze", "encoder.smell"]
    proc = subprocess.run([sys.executable, "-m", "savibench", *command], capture_output=True, text=True,
                          env={**os.environ, "COLUMNS": "300"})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    assert "'encoder.smell' is not a part" in proc.stderr


# --- options ---------------------------------------------------------------------------------------------------
class TurnThenWalk:
    """Decision k: one TURN_LEFT, then up to k FORWARDs (k = 9: never ends by itself, so the cap ends it)."""

    max_env_steps = 4

    def __init__(self, num_envs: int):
        self.left = np.zeros(num_envs, dtype=int)
        self.turned = np.zeros(num_envs, dtype=bool)
        self.resets: list[int] = []

    def reset(self, env):
        self.resets.append(env)

    def begin(self, envs, decisions, observations):
        self.left[envs], self.turned[envs] = decisions, False

    def next_actions(self, envs, observations):
        actions = np.where(self.turned[envs], MOVE_FORWARD, TURN_LEFT)
        ended = self.turned[envs] & (self.left[envs] == 0)
        self.left[envs] -= self.turned[envs]
        self.turned[envs] = True
        return actions, ended

    def features(self, observations):
        return {"options_begun": np.full(len(self.left), len(self.resets))}


def test_an_option_env_sums_the_rewards_of_the_env_steps_each_decision_covers():
    runtime = TaskRuntime("unheard", split="train", episode_count=1)
    controller = TurnThenWalk(2)
    options = OptionVectorEnv(controller, 2, runtime=runtime, observation_keys=("depth",))
    plain = BatchedAudioNavEnv(2, runtime=runtime, observation_keys=("depth",))
    observations, _ = options.reset(seed=3)
    plain.reset(seed=3)
    assert "options_begun" in observations and controller.resets == [0, 1]
    storage = RolloutStorage(3, {"depth": torch.as_tensor(observations["depth"])}, {"h": torch.zeros(2, 1)})
    expected_steps = [[2, 4], [1, 4], [3, 4]]  # decision k covers k + 1 env steps, at most max_env_steps
    for decisions, steps in zip([[1, 9], [0, 9], [2, 9]], expected_steps, strict=True):
        observations, rewards, terminated, truncated, infos = options.step(np.array(decisions))
        assert infos["env_steps"].tolist() == steps
        summed = np.zeros(2, dtype=np.float32)
        for k in range(max(steps)):
            primitive = np.array([TURN_LEFT if k == 0 else MOVE_FORWARD] * 2)
            acting = [env for env in range(2) if k < steps[env]]
            step_rewards, *_ = plain.batch.step(primitive[acting], acting, with_infos=False)
            summed[acting] += step_rewards
        np.testing.assert_allclose(rewards, summed, rtol=1e-6)
        storage.insert(torch.zeros(2, dtype=torch.long), torch.zeros(2), torch.zeros(2), torch.as_tensor(rewards),
                       {"depth": torch.as_tensor(observations["depth"])},
                       torch.as_tensor(~(terminated | truncated), dtype=torch.float32))
        np.testing.assert_allclose(storage.rewards[storage.steps - 1].numpy(), summed, rtol=1e-6)
    for env in range(2):
        assert plain.batch.states[env].node == options.batch.states[env].node
        assert plain.batch.states[env].heading == options.batch.states[env].heading
