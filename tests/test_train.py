"""The training stack: PPO learns on a fixed batch, resume restores state, DD-PPO ranks stay identical,
checkpoints round-trip with weights_only=True, and bad input gives one-line errors.

Runs use one train episode (so one train scene builds), two envs and 16-step rollouts.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import torch
import torch.distributed as dist

from savibench.envs.core import STOP
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError
from savibench.evaluate import EvalConfig, evaluate
from savibench.leaderboard import budget_text
from savibench.train.checkpoint import load_checkpoint, save_checkpoint
from savibench.train.curves import plot_runs, plot_training
from savibench.train.distributed import Workers
from savibench.train.ppo import PPO, PPOConfig
from savibench.train.trainer import TrainConfig, Trainer

STEPS_PER_UPDATE = 2 * 16


def small_config(agent: str = "chen", updates: int = 3, **overrides) -> TrainConfig:
    """A run of ``updates`` updates of 2 envs x 16 steps on one train episode."""
    settings = {"agent": agent, "task": "unheard", "preset": "cpu", "steps": updates * STEPS_PER_UPDATE,
                "num_envs": 2, "episodes": 1, "val_every": 0, "ppo": PPOConfig(rollout_steps=16), **overrides}
    return TrainConfig(**settings)


def train_records(run_dir) -> list[dict]:
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines]


def same_state(a: dict, b: dict) -> bool:
    """Whether two nested checkpoint payloads hold equal values (tensors compared exactly)."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_state(a[k], b[k]) for k in a)
    if isinstance(a, list | tuple):
        return len(a) == len(b) and all(same_state(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, torch.Tensor):
        return torch.equal(a, b)
    return a == b or (a != a and b != b)  # NaN equals NaN here


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    """A finished chen run of 8 updates (256 steps) with a final validation on one val episode."""
    run_dir = tmp_path_factory.mktemp("chen-run")
    trainer = Trainer(small_config(updates=8, val_every=100, val_episodes=1), run_dir)
    trainer.run()
    return trainer, run_dir


def test_training_runs_and_an_update_reduces_the_loss_on_a_fixed_batch(trained_run):
    trainer, run_dir = trained_run
    records = train_records(run_dir)
    train = [r for r in records if r["kind"] == "train"]
    assert [r["update"] for r in train] == list(range(1, 9)) and train[-1]["steps"] == 8 * STEPS_PER_UPDATE
    assert all(np.isfinite([r["loss"], r["value_loss"], r["entropy"]]).all() for r in train)
    assert records[-1]["kind"] == "val" and records[-1]["val_episodes"] == 1
    assert (run_dir / "best.pt").exists() and (run_dir / "checkpoint.pt").exists()
    trainer.start_envs()
    trainer.collect_rollout()
    (batch,) = trainer.storage.minibatches(1, np.random.default_rng(0))
    policy_only = PPO(copy.deepcopy(trainer.policy), PPOConfig(rollout_steps=16, value_coef=0.0, entropy_coef=0.0))
    policy_only.update(trainer.storage, np.random.default_rng(0))
    learner = PPO(copy.deepcopy(trainer.policy), PPOConfig(rollout_steps=16, epochs=8))  # 16 steps on one batch
    before = learner.evaluate_loss(trainer.storage)
    learner.update(trainer.storage, np.random.default_rng(0))
    assert learner.evaluate_loss(trainer.storage) < before - 1e-3
    with torch.no_grad():  # checked from first principles, not with the loss code under test
        logits = policy_only.policy(batch.inputs, batch.state, batch.masks).logits
        values = learner.policy(batch.inputs, batch.state, batch.masks).values
    log_probs = torch.log_softmax(logits, -1).gather(-1, batch.actions.unsqueeze(-1)).squeeze(-1)
    assert ((log_probs - batch.old_log_probs) * batch.advantages).mean() > 0  # towards better-than-expected actions
    assert ((values - batch.returns) ** 2).mean() < ((batch.old_values - batch.returns) ** 2).mean()
    assert plot_training(run_dir).stat().st_size > 10_000
    assert plot_runs([run_dir, run_dir], run_dir / "both.png").stat().st_size > 10_000


def test_the_pipelined_rollout_stores_what_each_env_and_the_policy_gave(trained_run):
    """The two env groups step in a worker while the policy acts on the other group; the storage must still
    hold, for every env, the observation each stored action led to and the policy's own log-probability."""
    trainer, _ = trained_run
    trainer.start_envs()
    assert len(trainer.groups) == 2
    seeds = [trainer.env_seed(g) for g in range(2)]
    trainer.collect_rollout()
    trainer.env.close()
    storage, steps = trainer.storage, trainer.storage.steps
    assert steps == 16
    inputs = {key: value[:steps] for key, value in storage.inputs.items()}
    with torch.no_grad():
        logits, values, _, _ = trainer.policy(inputs, storage.initial_state, storage.masks[:steps])
    log_probs = torch.log_softmax(logits, -1).gather(-1, storage.actions[:steps].unsqueeze(-1)).squeeze(-1)
    torch.testing.assert_close(log_probs, storage.log_probs[:steps], rtol=1e-4, atol=1e-5)
    torch.testing.assert_close(values, storage.values[:steps], rtol=1e-4, atol=1e-5)
    runtime = TaskRuntime("unheard", split="train", episode_count=1)
    for group, envs in enumerate(trainer.groups):
        env = BatchedAudioNavEnv(envs.stop - envs.start, runtime=runtime, observation_keys=trainer.observation_keys)
        observations, _ = env.reset(seed=seeds[group])
        for t in range(steps + 1):
            prepared = trainer.policy.prepare({key: torch.as_tensor(observations[key])
                                               for key in trainer.observation_keys})
            for key, value in prepared.items():  # stored as the encoder reads them
                np.testing.assert_array_equal(value.numpy(), storage.inputs[key][t, envs].numpy(),
                                              err_msg=f"{key} of group {group} at step {t}")
            if t < steps:
                observations, *_ = env.step(storage.actions[t, envs].numpy())


def test_checkpoint_round_trips_with_weights_only_and_loads_into_the_agent(trained_run):
    from savibench_agents.chen import ChenAgent

    _, run_dir = trained_run
    payload = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    assert payload["agent"] == "chen" and payload["steps"] == 8 * STEPS_PER_UPDATE and payload["update"] == 8
    assert payload["optimizer"]["state"] and payload["rng"][0]["numpy"]["bit_generator"] == "PCG64"
    batched, alone = ChenAgent(checkpoint=str(run_dir / "checkpoint.pt")), ChenAgent(checkpoint=str(run_dir))
    assert same_state(batched.policy.state_dict(), payload["policy"])
    assert batched.training_steps == 8 * STEPS_PER_UPDATE
    rng = np.random.default_rng(0)
    batched.begin_episode(0, 7)
    batched.begin_episode(1, 9)
    alone.begin_episode(0, 7)
    for _ in range(5):  # slot 0's actions depend on its seed only, not on the batch it is in
        obs = {"rgb": rng.integers(0, 256, (2, 64, 64, 3), dtype=np.uint8),
               "depth": rng.random((2, 64, 64, 1), dtype=np.float32),
               "spectrogram": rng.random((2, 65, 26, 2), dtype=np.float32)}
        together = batched.act([0, 1], obs, [{}, {}])
        assert together[0] == alone.act([0], {k: v[:1] for k, v in obs.items()}, [{}])[0]


def test_exported_weights_are_float16_small_and_evaluate_like_the_checkpoint(trained_run, tmp_path):
    from savibench_agents.chen import ChenAgent

    from savibench.train.checkpoint import export_weights

    _, run_dir = trained_run
    out = tmp_path / "chen.pt"
    export_weights(run_dir / "checkpoint.pt", out)
    payload = torch.load(out, weights_only=True)
    assert payload["exported"] and "optimizer" not in payload and "rng" not in payload
    assert all(v.dtype == torch.float16 for v in payload["policy"].values() if v.is_floating_point())
    assert out.stat().st_size < (run_dir / "checkpoint.pt").stat().st_size / 2
    shipped, full = ChenAgent(checkpoint=str(out)), ChenAgent(checkpoint=str(run_dir / "checkpoint.pt"))
    assert shipped.budget == full.budget and shipped.budget["training_preset"] == "cpu"
    for name, value in shipped.policy.state_dict().items():  # float16 rounding only
        assert value.dtype == torch.float32
        assert torch.allclose(value, full.policy.state_dict()[name], rtol=1e-3, atol=1e-4)


def test_shipped_weights_load_by_default_and_say_how_they_were_trained():
    from savibench_agents.avwan import AvwanAgent
    from savibench_agents.chen import ChenAgent
    from savibench_agents.objectgoal import ObjectGoalAgent

    from savibench.agents import make_agent

    for agent_class in (ChenAgent, ObjectGoalAgent, AvwanAgent):
        path = agent_class.default_checkpoint
        assert path is not None and path.endswith("-unheard-cpu.pt") and os.path.getsize(path) < 10_000_000
        agent = agent_class()
        assert agent.budget["training_task"] == "unheard" and agent.budget["training_preset"] == "cpu"
        assert agent.budget["training_steps"] > 100_000 and agent.observation_keys == agent_class.observation_keys
    for agent_class in (ChenAgent, AvwanAgent):  # their own weights for the distractor task, as eval picks them
        agent = make_agent(agent_class, task="distractor")
        path = agent.default_checkpoint
        assert path.endswith("-distractor-cpu.pt") and os.path.getsize(path) < 10_000_000
        assert agent.budget["training_task"] == "distractor"


def test_a_fresh_policy_rarely_stops_and_reads_audio_as_log_levels():
    from savibench_agents.chen import ChenAgent

    from savibench.train.encoders import audio_levels

    policy = ChenAgent.build_policy("cpu")
    inputs = {"rgb": torch.zeros(1, 8, 64, 64, 3, dtype=torch.uint8), "depth": torch.zeros(1, 8, 64, 64, 1),
              "spectrogram": torch.rand(1, 8, 65, 26, 2)}
    logits = policy(policy.prepare(inputs), policy.initial_state(8), torch.ones(1, 8)).logits
    stop = torch.softmax(logits, -1)[..., 0]
    assert torch.allclose(stop, torch.full_like(stop, 0.027), atol=0.005)  # ~37-step episodes at first
    levels = audio_levels(torch.log1p(torch.tensor([0.0, 1e-3, 1e-2, 1e-1, 1.0])))
    assert torch.all(levels[1:] > levels[:-1]) and levels[0] == pytest.approx((np.log(1e-3) + 4) / 2, abs=1e-5)
    assert levels[2] - levels[1] == pytest.approx((np.log(0.011) - np.log(0.002)) / 2, rel=1e-4)  # log, not linear


def test_bad_checkpoints_give_one_line_errors(trained_run, tmp_path):
    from savibench_agents.chen import ChenAgent
    from savibench_agents.objectgoal import ObjectGoalAgent

    class Unshipped(ChenAgent):
        default_checkpoint = None

    _, run_dir = trained_run
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint")
    foreign = tmp_path / "foreign.pt"
    torch.save({"weights": torch.zeros(2)}, foreign)
    relabelled = tmp_path / "relabelled.pt"
    save_checkpoint(relabelled, {**load_checkpoint(run_dir / "checkpoint.pt"), "agent": "objectgoal"})
    cases = [(lambda: ChenAgent(checkpoint=str(tmp_path / "missing.pt")), "does not exist"),
             (lambda: Unshipped(), "has no shipped checkpoint"),
             (lambda: ChenAgent(checkpoint=str(garbage)), "cannot be read"),
             (lambda: ChenAgent(checkpoint=str(foreign)), "is not a savibench training checkpoint"),
             (lambda: ObjectGoalAgent(checkpoint=str(run_dir / "best.pt")), "trained for agent 'chen', not"),
             (lambda: ObjectGoalAgent(checkpoint=str(relabelled)), "does not fit agent 'objectgoal'")]
    for make, message in cases:
        with pytest.raises(SavibenchError, match=message) as caught:
            make()
        assert "\n" not in str(caught.value)


def test_resume_after_a_kill_continues_from_the_saved_update_with_identical_state(tmp_path):
    run_dir = tmp_path / "run"
    trainer = Trainer(small_config(updates=4), run_dir)
    saved: dict = {}

    def kill_after_the_third_update(record: dict) -> None:
        if record["update"] == 2:
            saved.update(trainer.checkpoint())  # the in-memory state the update-2 checkpoint gets
        if record["update"] == 3:  # its metrics line is written, its checkpoint is not
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        trainer.run(on_record=kill_after_the_third_update)
    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    resumed = Trainer(small_config(updates=4), run_dir, resume=True)
    assert resumed.update == 2 and resumed.steps == 2 * STEPS_PER_UPDATE
    assert same_state(resumed.checkpoint(), saved)
    assert [r["update"] for r in train_records(run_dir)] == [1, 2]
    resumed.run()
    assert [r["update"] for r in train_records(run_dir)] == [1, 2, 3, 4]
    again = Trainer(small_config(updates=4), copy, resume=True)
    again.run()  # the same checkpoint resumes to the same parameters
    assert same_state(again.checkpoint()["policy"], resumed.checkpoint()["policy"])
    assert not same_state(resumed.checkpoint()["policy"], saved["policy"])


DDPPO_SCRIPT = """
    import sys, torch
    from savibench.train.distributed import Workers
    from savibench.train.ppo import PPO, PPOConfig
    from savibench.train.trainer import TrainConfig, Trainer

    workers = Workers.from_environment()
    config = TrainConfig(agent="chen", steps=2 * 2 * 2 * 16, num_envs=2, episodes=1, val_every=0,
                         ppo=PPOConfig(rollout_steps=16))
    trainer = Trainer(config, sys.argv[1], workers=workers)
    initial = {k: v.clone() for k, v in trainer.policy.state_dict().items()}
    trainer.run()
    torch.save({"initial": initial, "final": trainer.policy.state_dict(), "steps": trainer.steps},
               f"{sys.argv[1]}/rank{workers.rank}.pt")
    workers.close()
"""


def test_stop_warmup_masks_the_policys_stop_and_the_trainer_stops_on_view_points(tmp_path):
    trainer = Trainer(small_config(updates=3, stop_warmup=2 * STEPS_PER_UPDATE), tmp_path)
    trainer.start_envs()
    records = []
    for _ in range(3):
        warm = trainer.stop_warmup_active
        records.append(trainer.train_update())
        assert not warm or bool((trainer.storage.actions != STOP).all())  # the policy's own actions
    assert [r["stop_warmup"] for r in records] == [True, True, False] and trainer.policy.can_stop
    trainer.steps = 0  # back in the warm-up: where the view-point flag is set, the trainer STOPs
    trainer.train_update()
    trainer.collector.on_view_point[:] = True
    ended = trainer.collect_rollout()
    trainer.env.close()
    assert len(ended) >= 2 and bool((trainer.storage.actions[0] != STOP).all())
    import savibench.train.trainer as trainer_module

    seen = []
    real_run_episodes = trainer_module.run_episodes

    def recording_run_episodes(agent, *args, **kwargs):
        seen.append(agent.policy.can_stop)
        return real_run_episodes(agent, *args, **kwargs)

    trainer_module.run_episodes = recording_run_episodes
    try:
        trainer.config = dataclasses.replace(trainer.config, val_episodes=1)
        trainer.validate()  # during the warm-up, validated as it would be evaluated: with its own STOP
    finally:
        trainer_module.run_episodes = real_run_episodes
    assert seen == [True] and not trainer.policy.can_stop
    with pytest.raises(SavibenchError, match="--stop-warmup does nothing for agent 'objectgoal'"):
        Trainer(small_config("objectgoal", stop_warmup=100), tmp_path / "objectgoal")
    assert "stop warm-up 0.80M" in budget_text({"budget": {"training_steps": 2_000_000, "training_preset": "cpu",
                                                           "training_stop_warmup": 800_000}})
    with pytest.raises(SavibenchError, match="--stop-warmup -1"):
        small_config(stop_warmup=-1).resolved()


def test_two_rank_ddppo_keeps_identical_parameters(trained_run, tmp_path):
    script = tmp_path / "ddppo.py"
    script.write_text(textwrap.dedent(DDPPO_SCRIPT))
    proc = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2", str(script),
                           str(tmp_path)], capture_output=True, text=True, timeout=240,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=True) for r in (0, 1)]
    assert ranks[0]["steps"] == ranks[1]["steps"] == 2 * 2 * 2 * 16  # both workers' steps counted
    assert same_state(ranks[0]["final"], ranks[1]["final"])
    assert not same_state(ranks[0]["final"], ranks[0]["initial"])
    assert (tmp_path / "checkpoint.pt").exists()


def test_stragglers_are_preempted_once_60_percent_of_workers_finish():
    workers = Workers(rank=4, world_size=5, store=dist.HashStore())
    for _ in range(2):
        workers.store.add("rollout-7", 1)
    assert not workers.should_preempt(7, step=100, rollout_steps=150)  # 2 of 5 finished
    workers.store.add("rollout-7", 1)
    assert workers.should_preempt(7, step=100, rollout_steps=150)  # 3 of 5
    assert not workers.should_preempt(7, step=30, rollout_steps=150)  # under a quarter of the rollout
    assert not workers.should_preempt(8, step=100, rollout_steps=150)  # counts are per update


def test_objectgoal_trains_on_the_privileged_category_with_perfect_stopping(tmp_path):
    trainer = Trainer(small_config("objectgoal", updates=1), tmp_path)
    assert trainer.run()["steps"] == STEPS_PER_UPDATE
    assert trainer.storage.inputs.keys() == {"view", "category"}  # prepared: the float RGB-D view
    assert not (trainer.storage.actions == 0).any()  # perfect stopping: its policy never STOPs itself
    first = {key: value[:1] for key, value in trainer.storage.inputs.items()}
    logits = trainer.policy(first, trainer.policy.initial_state(2), torch.ones(1, 2)).logits
    assert torch.softmax(logits, -1)[..., 0].max() == 0 and torch.isfinite(torch.log_softmax(logits, -1)).all()


def test_bad_input_errors(trained_run, tmp_path):
    _, run_dir = trained_run
    not_a_dir = tmp_path / "file"
    not_a_dir.write_text("")
    cases = [(small_config("chne"), tmp_path / "a", False, "unknown agent 'chne'. Did you mean 'chen'"),
             (small_config("random"), tmp_path / "b", False, "does not train"),
             (small_config(preset="gpu"), tmp_path / "c", False, "unknown training preset 'gpu'"),
             (small_config(num_envs=1), tmp_path / "d", False, "too few"),
             (small_config(), not_a_dir / "run", False, "cannot write to run directory"),
             (small_config(), run_dir, False, "already holds a training run; pass --resume"),
             (small_config("objectgoal"), run_dir, True, "holds a run of agent 'chen' on task 'unheard'"),
             (small_config(task="heard"), run_dir, True, "holds a run of agent 'chen' on task 'unheard'")]
    for config, out, resume, message in cases:
        with pytest.raises(SavibenchError, match=message):
            Trainer(config, out, resume=resume)


def test_cli_errors_are_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "savibench", "train", "--agent", "random", "--out", str(tmp_path)],
                          capture_output=True, text=True, env={**os.environ, "COLUMNS": "300"})
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "agent 'random' does not train" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
    export = subprocess.run([sys.executable, "-m", "savibench", "agents", "export", str(tmp_path / "missing.pt"),
                             "--out", str(tmp_path / "out.pt")], capture_output=True, text=True,
                            env={**os.environ, "COLUMNS": "300"})
    assert export.returncode == 2 and "does not exist" in export.stderr and "Traceback" not in export.stderr


def test_training_benchmark_reports_its_figures():
    from savibench.bench.train_bench import run_train_bench

    r = run_train_bench(agent="objectgoal", num_envs=2, episodes=1, updates=1, warmup=0, threads=1)
    assert r["steps_per_second"] > 0 and r["rollout_steps"] == 64 and r["flops_per_step"] > 1e6
    shares = r["shares"]  # of the learner's time; the env worker's busy time overlaps the policy's
    assert abs(shares["env"] + shares["act"] + shares["update"] - 1.0) < 0.2 and r["top"]
    assert 0.0 < shares["env_busy"] < 1.0


def test_the_training_benchmark_times_a_stage_with_another_memory_size_and_refuses_one_it_cannot():
    from savibench.bench.train_bench import stage_settings

    frozen = ("encoder.rgb", "encoder.depth", "encoder.audio", "encoder.action")
    assert stage_settings("smt", None) == (2, {"memory_size": 150, "freeze": frozen})
    assert stage_settings("smt", 2, memory_size=1) == (2, {"memory_size": 1, "freeze": frozen})
    assert stage_settings("savi", 1) == (1, {"memory_size": 1, "freeze": ()})
    with pytest.raises(SavibenchError, match="--memory-size 0 holds no step"):
        stage_settings("smt", 2, memory_size=0)
    with pytest.raises(SavibenchError, match="agent 'chen' trains in one stage without a scene memory"):
        stage_settings("chen", None, memory_size=1)


def test_the_policys_preparation_of_its_inputs_is_not_counted_as_waiting_for_the_env(monkeypatch):
    """A stage-2 memory policy encodes each observation in ``prepare``: the learner's own work, which the
    rollout's "waiting for env" share once swallowed (SMT's 51 % wait against a worker busy 9 %)."""
    import time

    from savibench.bench.train_bench import run_train_bench
    from savibench.train.policy import RecurrentActorCritic

    prepare = RecurrentActorCritic.prepare

    def slow_prepare(self, observations):
        time.sleep(0.02)
        return prepare(self, observations)

    monkeypatch.setattr(RecurrentActorCritic, "prepare", slow_prepare)
    r = run_train_bench(agent="objectgoal", num_envs=2, episodes=1, updates=1, warmup=0, threads=1)
    assert r["shares"]["act"] > 2 * r["shares"]["env"]


def test_chen_reads_the_target_category_where_the_task_gives_it(trained_run, tmp_path):
    from savibench_agents.chen import ChenAgent

    run_dir = tmp_path / "distractor"
    Trainer(small_config(task="distractor", updates=1), run_dir).run()
    payload = load_checkpoint(run_dir / "checkpoint.pt")
    assert payload["observation_keys"] == ["rgb", "depth", "spectrogram", "category"]
    agent = ChenAgent(checkpoint=str(run_dir / "checkpoint.pt"))
    assert agent.observation_keys == ("rgb", "depth", "spectrogram", "category")
    with pytest.raises(SavibenchError, match="needs observation 'category'"):  # unheard does not give it
        evaluate(EvalConfig(task="unheard", agent="chen", checkpoint=str(run_dir / "checkpoint.pt"), num_episodes=1))
    _, unheard_run = trained_run  # a checkpoint written before policies recorded their keys
    older = tmp_path / "older.pt"
    save_checkpoint(older, {k: v for k, v in load_checkpoint(unheard_run / "checkpoint.pt").items()
                            if k != "observation_keys"})
    assert ChenAgent(checkpoint=str(older)).observation_keys == ChenAgent.observation_keys


def test_pointgoal_reads_the_goal_vector_and_its_sounding_variant_only_while_the_target_sounds(tmp_path):
    from savibench_agents.pointgoal import SoundingPointGoalAgent

    trainer = Trainer(small_config("pointgoal", updates=1), tmp_path)
    assert trainer.run()["steps"] == STEPS_PER_UPDATE
    assert trainer.storage.inputs.keys() == {"view", "goal"}
    assert (trainer.storage.inputs["goal"][..., 3] == 1).all()  # always shown
    policy = SoundingPointGoalAgent.build_policy("cpu")
    observations = {"rgb": torch.zeros(2, 64, 64, 3, dtype=torch.uint8), "depth": torch.zeros(2, 64, 64, 1),
                    "goal_vector": torch.tensor([[5.0, -2.0, 5.4], [5.0, -2.0, 5.4]]),
                    "sound_on": torch.tensor([True, False])}
    goal = policy.prepare(observations)["goal"]
    torch.testing.assert_close(goal, torch.tensor([[0.5, -0.2, 0.54, 1.0], [0.0, 0.0, 0.0, 0.0]]))


def test_the_live_view_says_when_the_policy_stops_almost_at_once():
    from rich.console import Console

    from savibench.cli.train import TrainingView

    def record(steps: int, episodes: int) -> dict:
        return {"kind": "train", "steps": steps, "update_episodes": episodes, "steps_per_second": 100.0,
                "success": 0.0, "spl": 0.0, "update": 1, "episodes": episodes, "reward": 0.0, "policy_loss": 0.0,
                "value_loss": 0.0, "entropy": 1.0, "env_seconds": 1.0, "act_seconds": 1.0, "update_seconds": 1.0}

    def shown(view: TrainingView) -> str:
        console = Console(width=200, record=True)
        console.print(view)
        return console.export_text()

    view = TrainingView("chen on distractor", 10_000)
    view.add(record(2048, 20))
    view.add(record(4096, 20))  # ~100-step episodes
    assert "STOPs almost at once" not in shown(view)
    view.add(record(6144, 700))  # ~3-step episodes
    assert "episodes last 2.9 steps: the policy STOPs almost at once" in shown(view)


def test_a_two_stage_runs_curve_continues_stage_one_over_the_whole_budget(tmp_path):
    from savibench.train.curves import read_run_metrics

    def write(folder, records, stages=None):
        folder.mkdir(parents=True)
        (folder / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
        (folder / "run.json").write_text(json.dumps({"stages": stages or [], "config": {"steps": 40}}))

    run = tmp_path / "savi"
    write(run / "stage-1", [{"kind": "train", "update": 1, "steps": 10}, {"kind": "train", "update": 2, "steps": 20},
                            {"kind": "val", "update": 2, "steps": 20, "val_success": 0.5},
                            {"kind": "train", "update": 3, "steps": 30},
                            {"kind": "val", "update": 3, "steps": 30, "val_success": 0.0}])
    train, val, boundaries = read_run_metrics(run)  # stage 2 not started: stage 1 alone
    assert [r["steps"] for r in train] == [10, 20, 30] and boundaries == []
    (run / "metrics.jsonl").write_text("")
    (run / "run.json").write_text(json.dumps({"stages": [{"steps": 20}], "config": {"steps": 20}}))
    assert [r["steps"] for r in read_run_metrics(run)[0]] == [10, 20, 30]  # stage 2 has no update yet
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in (
        {"kind": "train", "update": 1, "steps": 5}, {"kind": "val", "update": 1, "steps": 5, "val_success": 0.25})))
    train, val, boundaries = read_run_metrics(run)  # stage 2 began at stage 1's best (20), not its last update
    assert [r["steps"] for r in train] == [10, 20, 25] and [r["steps"] for r in val] == [20, 25]
    assert boundaries == [20] and val[-1]["val_success"] == 0.25
    single = tmp_path / "chen"
    write(single, [{"kind": "train", "update": 1, "steps": 7}])
    assert [r["steps"] for r in read_run_metrics(single)[0]] == [7] and read_run_metrics(single)[2] == []
    with pytest.raises(SavibenchError, match="no metrics.jsonl"):
        read_run_metrics(tmp_path / "nothing")


def test_episode_length_of_a_run_whose_stage_one_is_another_runs_counts_from_that_stage_s_end():
    from savibench.train.curves import episode_curve

    # an ablation's stage 2 (its stage 1 shared, 1,000 steps): two updates of 100 steps, 4 and 5 episodes ended
    train = [{"kind": "train", "update": u, "steps": 1000 + 100 * u, "update_episodes": e, "success": 0.5}
             for u, e in ((1, 4), (2, 5))]
    steps, length = episode_curve(train, "length", boundaries=[1000])
    assert steps.tolist() == [1100, 1200] and length.tolist() == [25.0, 20.0]  # not 1,100 steps for 4 episodes
    assert episode_curve(train, "success", [1000])[1].tolist() == [0.5, 0.5]
    own = [{**record, "steps": record["steps"] - 1000} for record in train]  # a run of its own: from 0
    assert episode_curve(own, "length")[1].tolist() == [25.0, 20.0]
