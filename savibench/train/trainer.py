"""The training loop: batched env -> rollout -> PPO update, with metrics, validation and checkpoints.

One process is the default; under ``torchrun --nproc_per_node=P`` every process is a DD-PPO worker
with its own envs (see :mod:`savibench.train.distributed`) and rank 0 writes the run directory::

    RUN_DIR/run.json        the resolved configuration (checked on --resume)
    RUN_DIR/metrics.jsonl   one JSON line per update ("kind": "train"), plus one per validation ("val")
    RUN_DIR/checkpoint.pt   the latest checkpoint, rewritten atomically every ``checkpoint_every`` updates
    RUN_DIR/best.pt         the checkpoint with the best validation SPL (the later one on ties)

Training uses the task's *train* split (train scenes, the train third of every clip) and validates
on its *val* split. Resuming restores the policy, the optimiser, every worker's random generators
and the counters of the last checkpoint; the envs then restart with episodes drawn from a seed
derived from (seed, rank, update, env group), so a resumed run is deterministic given its checkpoint, although
the episodes that were running at the kill are not continued.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from savibench.agents import get_plugin
from savibench.envs.core import STOP
from savibench.envs.pipeline import EnvGroups, group_slices
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv
from savibench.errors import SavibenchError, unknown
from savibench.evaluate import run_episodes
from savibench.sim.cache import atomic_write_bytes
from savibench.tasks import Task, load_task
from savibench.train import BEST_NAME, CHECKPOINT_NAME, METRICS_FILE, RUN_FILE
from savibench.train import checkpoint as checkpoints
from savibench.train.distributed import Workers
from savibench.train.policy import policy_inputs
from savibench.train.ppo import PPO, PPOConfig
from savibench.train.rollout import RolloutStorage

EPISODE_METRICS = ("success", "spl", "sna", "dtg", "sws")
ENV_GROUPS = 2  # env groups the rollout alternates between, so the policy and the env overlap


@dataclass(frozen=True)
class TrainPreset:
    """Default budget and schedule of a training preset (its network widths are in :mod:`encoders`)."""

    steps: int  # env steps over all workers
    num_envs: int  # envs per worker
    val_every: int  # updates between validation runs
    val_episodes: int  # val split episodes per validation run
    ppo: PPOConfig = field(default_factory=PPOConfig)  # PPO hyperparameters


# The cpu preset's learning rate is 4x the official one. The official schedule makes 4 Adam steps
# of 2.5e-4 per rollout and saturates after ~8,000 updates (100M steps on 32 GPUs); a two-hour run
# on two cores makes ~500 such updates, in which chen did not move off a uniform policy (entropy
# still 1.386 after 16 updates, 0.97 of it after 53). Rollouts are 64 steps of 32 envs
# (2,048 steps per update; the official worker's are 150 x 10): each policy call (16 envs per
# pipelined group) and each GRU step of the update then serve twice the samples of 16 envs for
# about the same fixed cost. `savibench bench train` measured 1,066 end-to-end steps/s against 886
# with 16 envs (2 cores); pointgoal learnt with it (63.6 % unheard Success after 1M steps).
CPU_PPO = PPOConfig(lr=1e-3, rollout_steps=64)
CPU_ENVS = 32

TRAIN_PRESETS = {
    "cpu": TrainPreset(steps=5_000_000, num_envs=CPU_ENVS, val_every=50, val_episodes=50, ppo=CPU_PPO),
    "paper": TrainPreset(steps=300_000_000, num_envs=10, val_every=500, val_episodes=500),
}


@dataclass(frozen=True)
class TrainConfig:
    """What a training run is; None fields take the training preset's value."""

    agent: str  # agent plugin name; its class must have trains = True
    task: str = "unheard"  # task name or TOML path; training uses its train split
    preset: str = "cpu"  # training preset: network widths and default budget (cpu or paper)
    steps: int | None = None  # total env steps over all workers
    num_envs: int | None = None  # envs per worker
    seed: int = 0  # seeds the weights, the action sampling, the minibatch order and the episode draws
    episodes: int | None = None  # train-split episodes to generate (None: the task's preset count)
    val_every: int | None = None  # updates between validation runs; 0 for none
    val_episodes: int | None = None  # val-split episodes per validation run
    checkpoint_every: int = 1  # updates between checkpoints (1: a kill loses at most one update)
    stop_warmup: int = 0  # env steps at the start in which the trainer STOPs on goal view points (see Trainer)
    device: str = "cpu"  # torch device of the policy and the rollout
    ppo: PPOConfig | None = None  # None: the training preset's

    def resolved(self) -> TrainConfig:
        """This configuration with the preset's defaults filled in, checked."""
        if self.preset not in TRAIN_PRESETS:
            raise unknown("training preset", self.preset, TRAIN_PRESETS)
        preset = TRAIN_PRESETS[self.preset]
        config = dataclasses.replace(
            self, steps=self.steps if self.steps is not None else preset.steps,
            num_envs=self.num_envs or preset.num_envs,
            val_every=self.val_every if self.val_every is not None else preset.val_every,
            val_episodes=self.val_episodes or preset.val_episodes, ppo=self.ppo or preset.ppo)
        if config.num_envs < config.ppo.num_minibatches:
            raise SavibenchError(f"--envs {config.num_envs} is too few: PPO splits the envs into "
                                 f"{config.ppo.num_minibatches} minibatches; use at least that many.")
        if config.steps < 1:
            raise SavibenchError(f"--steps {config.steps} must be at least 1.")
        if config.stop_warmup < 0:
            raise SavibenchError(f"--stop-warmup {config.stop_warmup} must be 0 (none) or a number of env steps.")
        return config

    def to_dict(self) -> dict:
        """The configuration as plain data (for run.json and checkpoints)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> TrainConfig:
        """The inverse of :meth:`to_dict`."""
        return cls(**{**data, "ppo": PPOConfig(**data["ppo"]) if data.get("ppo") else None})


def trainable_agent(name: str, task: Task) -> tuple[type, tuple[str, ...]]:
    """The class of learning agent ``name`` and the observation keys its policy reads on ``task`` (its
    ``observation_keys_for`` the task's, else its declared ones); one-line errors for an agent that does
    not train or needs an observation the task does not give."""
    agent_class = get_plugin(name).load()
    if not getattr(agent_class, "trains", False):
        raise SavibenchError(f"agent {name!r} does not train (its class has trains = False); "
                             "choose a learning agent, e.g. chen or objectgoal.")
    task.require_observations(agent_class.observation_keys, f"agent {name!r}")
    keys_for = getattr(agent_class, "observation_keys_for", None)
    return agent_class, tuple(keys_for(task.observations) if keys_for else agent_class.observation_keys)


def _derived_seed(*parts: int) -> int:
    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def _train_envs(task: str, episodes: int | None, keys: tuple[str, ...], sizes: list[int]) -> list[BatchedAudioNavEnv]:
    """The train-split vector envs of the env groups, sharing one runtime (built in the env worker)."""
    runtime = TaskRuntime(task, split="train", episode_count=episodes)
    return [BatchedAudioNavEnv(size, runtime=runtime, observation_keys=keys) for size in sizes]


def _part(inputs: dict[str, torch.Tensor], envs: slice) -> dict[str, torch.Tensor]:
    return {key: value[envs] for key, value in inputs.items()}


def _joined(parts: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Per-group inputs, each (n_g, ...), joined along the env axis."""
    return {key: torch.cat([part[key] for part in parts]) for key in parts[0]}


class Trainer:
    """One training run in ``run_dir`` (see the module docstring).

    With ``stop_warmup`` > 0 the run starts with a privileged curriculum: until that many env steps,
    the policy's STOP is masked and the trainer STOPs for it on a goal view point (the evaluator's
    perfect stopping), so early training rewards reaching the goal instead of quitting. Without it,
    a fresh policy's random walk drifts away from the goal (negative shaping reward) while STOP ends
    the episode at -0.01, and PPO can settle on STOPping at once, where it stays: its entropy goes to
    0 and no step is explored again (2 of 3 seeds on a single train episode). The policy never sees
    the privileged fact; evaluation never stops for an agent that does not declare perfect stopping.
    """

    def __init__(self, config: TrainConfig, run_dir: str | Path, resume: bool = False,
                 workers: Workers | None = None):
        self.workers = workers or Workers()
        self.run_dir = Path(run_dir)
        task = load_task(config.task)
        self.agent_class, self.observation_keys = trainable_agent(config.agent, task)
        self.task_name = task.name
        saved_config, saved = self.workers.from_main(lambda: self._prepare_run_dir(config, resume))
        if saved is not None:  # a resumed policy reads what it was built for (checkpoints before keys: the agent's)
            self.observation_keys = tuple(saved.get("observation_keys") or self.agent_class.observation_keys)
        if saved_config is not None:
            steps = config.steps if config.steps is not None else saved_config["steps"]
            config = dataclasses.replace(TrainConfig.from_dict(saved_config), steps=steps)
        self.config = config.resolved()
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.config.seed)
            policy = self.agent_class.build_policy(self.config.preset, self.observation_keys)
            self.policy = policy.to(self.config.device)
        self.workers.broadcast_parameters(self.policy)
        sync = self.workers.average_gradients if self.workers.distributed else None
        self.ppo = PPO(self.policy, self.config.ppo, sync_gradients=sync)
        self._policy_can_stop = self.policy.can_stop
        self._perfect_stopping = bool(getattr(self.agent_class, "perfect_stopping", False))
        self.env: EnvGroups | None = None
        if self.config.stop_warmup and self._perfect_stopping:
            raise SavibenchError(f"--stop-warmup does nothing for agent {self.config.agent!r}: it trains with perfect "
                                 "stopping throughout; leave the option out.")
        rank = self.workers.rank
        self.rng = np.random.default_rng([self.config.seed, rank, 2])
        self.sampler = torch.Generator(self.config.device).manual_seed(_derived_seed(self.config.seed, rank, 1))
        self.update = self.steps = self.episodes = 0
        self.wall_seconds = 0.0
        self.best_val_spl = math.nan
        if saved is not None:
            self._restore(saved)
        elif saved_config is None and self.workers.is_main:
            atomic_write_bytes(self.run_dir / RUN_FILE, json.dumps(self._run_header(), indent=1).encode())
        self._val_runtime: TaskRuntime | None = None

    # --- run directory ---------------------------------------------------------------------
    def _run_header(self) -> dict:
        return {"agent": self.config.agent, "agent_version": str(self.agent_class.version), "task": self.task_name,
                "preset": self.config.preset, "world_size": self.workers.world_size,
                "observation_keys": list(self.observation_keys), "config": self.config.to_dict()}

    def _prepare_run_dir(self, config: TrainConfig, resume: bool) -> tuple[dict | None, dict | None]:
        """Check ``run_dir`` can be written and, on resume, holds this run: its saved configuration and
        latest checkpoint (each None when there is none yet). Rank 0 decides for every worker."""
        try:
            self.run_dir.mkdir(parents=True, exist_ok=True)
            probe = self.run_dir / ".probe"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise SavibenchError(f"cannot write to run directory {str(self.run_dir)!r} ({exc.strerror or exc}); "
                                 "choose a writable --out.") from None
        header_path = self.run_dir / RUN_FILE
        if not header_path.exists():
            return None, None
        if not resume:
            raise SavibenchError(f"{str(self.run_dir)!r} already holds a training run; pass --resume to continue it "
                                 "or choose another --out.")
        header = json.loads(header_path.read_text())
        wanted = {"agent": config.agent, "task": self.task_name, "preset": config.preset}
        if any(header.get(key) != value for key, value in wanted.items()):
            raise SavibenchError(f"{str(self.run_dir)!r} holds a run of agent {header.get('agent')!r} on task "
                                 f"{header.get('task')!r} (preset {header.get('preset')!r}), not {config.agent!r} on "
                                 f"{self.task_name!r} ({config.preset!r}); resume with those or choose another --out.")
        if header.get("world_size") != self.workers.world_size:
            raise SavibenchError(f"{str(self.run_dir)!r} was trained with {header.get('world_size')} workers; resume "
                                 f"it with torchrun --nproc_per_node={header.get('world_size')}.")
        if not (self.run_dir / CHECKPOINT_NAME).exists():
            return header["config"], None  # killed before its first checkpoint: start over
        saved = checkpoints.load_checkpoint(self.run_dir / CHECKPOINT_NAME, agent=config.agent)
        return saved["config"], saved

    def _restore(self, saved: dict) -> None:
        self.policy.load_state_dict(saved["policy"])
        self.ppo.optimizer.load_state_dict(saved["optimizer"])
        state = saved["rng"][self.workers.rank]
        self.rng.bit_generator.state = state["numpy"]
        self.sampler.set_state(state["torch"])
        self.update, self.steps, self.episodes = saved["update"], saved["steps"], saved["episodes"]
        self.wall_seconds = saved["wall_seconds"]
        self.best_val_spl = saved["best_val_spl"]
        if self.workers.is_main:
            self._truncate_metrics()

    def _truncate_metrics(self) -> None:
        """Drop metric lines of updates after the checkpoint (written before a kill, then lost)."""
        path = self.run_dir / METRICS_FILE
        if path.exists():
            kept = [line for line in path.read_text().splitlines()
                    if line.strip() and json.loads(line)["update"] <= self.update]
            atomic_write_bytes(path, "".join(f"{line}\n" for line in kept).encode())

    def checkpoint(self) -> dict:
        """A snapshot of everything a resume needs, as weights_only-loadable data (collective under DD-PPO)."""
        rng = self.workers.gather({"numpy": self.rng.bit_generator.state, "torch": self.sampler.get_state()})
        return {"format": checkpoints.FORMAT, "format_version": checkpoints.FORMAT_VERSION, "agent": self.config.agent,
                "agent_version": str(self.agent_class.version), "task": self.task_name, "preset": self.config.preset,
                "config": self.config.to_dict(), "observation_keys": list(self.observation_keys),
                "update": self.update, "steps": self.steps,
                "episodes": self.episodes, "wall_seconds": self.wall_seconds,
                "world_size": self.workers.world_size,
                "policy": {k: v.detach().cpu().clone() for k, v in self.policy.state_dict().items()},
                "optimizer": copy.deepcopy(self.ppo.optimizer.state_dict()), "rng": rng,
                "best_val_spl": self.best_val_spl}

    # --- envs and rollouts -------------------------------------------------------------------
    def start_envs(self) -> None:
        """Build the train-split envs and start their episodes (``run`` does it; call it before ``train_update``)."""
        config = self.config
        if self.env is not None:
            self.env.close()
        self.groups = group_slices(config.num_envs, ENV_GROUPS)
        self.env = EnvGroups(functools.partial(_train_envs, config.task, config.episodes, self.observation_keys,
                                               [group.stop - group.start for group in self.groups]))
        resets = [self.env.reset(g, self.env_seed(g)) for g in range(len(self.groups))]
        self.hidden = self.policy.initial_state(config.num_envs)
        self.storage = RolloutStorage(config.ppo.rollout_steps,
                                      _joined([self._inputs(*reset) for reset in resets]), self.hidden)
        self.returns = np.zeros(config.num_envs)
        self.on_view_point = np.concatenate([np.asarray(infos["privileged"]["on_view_point"], dtype=bool)
                                             for _, infos in resets])

    def env_seed(self, group: int) -> int:
        """The seed env group ``group`` is reset with when the envs start (at this update, on this rank)."""
        return _derived_seed(self.config.seed, self.workers.rank, self.update, group)

    def _inputs(self, observations: dict, infos: dict) -> dict[str, torch.Tensor]:
        privileged = {key: infos["privileged"][key] for key in self.agent_class.privileged_keys}
        inputs = policy_inputs(observations, privileged, self.observation_keys,
                               self.agent_class.privileged_keys)
        return self.policy.prepare({key: value.to(self.config.device) for key, value in inputs.items()})

    def _act(self, group: int, inputs: dict[str, torch.Tensor], masks: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """Sample the actions of one group's envs, send them to the env worker; actions, log-probs, values."""
        envs = self.groups[group]
        actions, log_probs, values, self.hidden[envs] = self.policy.act(inputs, self.hidden[envs], masks, self.sampler)
        env_actions = actions.cpu().numpy()
        if self._perfect_stopping or self.stop_warmup_active:
            env_actions = np.where(self.on_view_point[envs], STOP, env_actions)
        self.env.step_async(group, env_actions)
        return actions, log_probs, values

    def _received(self, group: int, ended: list[dict]) -> tuple[dict[str, torch.Tensor], torch.Tensor, np.ndarray]:
        """Collect one group's step from the env worker: its next inputs, masks and rewards; ended episodes'
        metrics are appended to ``ended``."""
        envs = self.groups[group]
        observations, rewards, terminated, truncated, infos = self.env.step_wait(group)
        done = terminated | truncated
        returns = self.returns[envs]
        returns += rewards
        for i in np.nonzero(done)[0]:
            metrics = infos["final_info"]["metrics"]
            ended.append({**{m: float(metrics[m][i]) for m in EPISODE_METRICS}, "reward": float(returns[i])})
            returns[i] = 0.0
        self.on_view_point[envs] = np.asarray(infos["privileged"]["on_view_point"], dtype=bool)
        masks = torch.as_tensor(~done, dtype=torch.float32, device=self.config.device)
        return self._inputs(observations, infos), masks, rewards

    def collect_rollout(self, timing: dict | None = None) -> list[dict]:
        """Fill the rollout storage (ending early if preempted) and compute its returns; the metrics of the
        episodes that ended in it. ``timing`` accumulates ``act_seconds`` (policy and bookkeeping),
        ``env_seconds`` (waiting for the env worker) and ``env_busy_seconds`` (the worker's own time).

        The env groups are pipelined: while the worker steps one group, the policy acts on the next
        group's newest inputs, so the policy and the env overlap and every action is on-policy."""
        timing = timing if timing is not None else {}
        for name in ("env_seconds", "act_seconds", "env_busy_seconds"):
            timing.setdefault(name, 0.0)
        storage, ended = self.storage, []
        started = time.perf_counter()
        threads = torch.get_num_threads()
        torch.set_num_threads(max(1, threads - 1))  # one core is the env worker's during the rollout
        try:
            waited = self._fill_storage(ended)
        finally:
            torch.set_num_threads(threads)
        self.workers.finish_rollout(self.update)
        timing["env_seconds"] += waited
        timing["act_seconds"] += time.perf_counter() - started - waited
        timing["env_busy_seconds"] += self.env.busy_seconds()
        inputs, masks = storage.current()
        storage.compute_returns(self.policy.value(inputs, self.hidden, masks), self.config.ppo.gamma,
                                self.config.ppo.gae_lambda)
        return ended

    def _fill_storage(self, ended: list[dict]) -> float:
        """The pipelined steps of one rollout (see :meth:`collect_rollout`); seconds spent waiting for the env."""
        storage, device, waited = self.storage, self.config.device, 0.0
        inputs, masks = storage.current()
        acted = [self._act(g, _part(inputs, envs), masks[envs]) for g, envs in enumerate(self.groups)]
        for step in range(storage.num_steps):
            more = step + 1 < storage.num_steps and not self.workers.should_preempt(
                self.update, step + 1, storage.num_steps)
            received, following = [], []
            for group in range(len(self.groups)):
                wait_start = time.perf_counter()
                received.append(self._received(group, ended))
                waited += time.perf_counter() - wait_start
                if more:
                    following.append(self._act(group, *received[-1][:2]))
            actions, log_probs, values = (torch.cat(part) for part in zip(*acted, strict=True))
            next_inputs = _joined([r[0] for r in received])
            storage.insert(actions, log_probs, values,
                           torch.as_tensor(np.concatenate([r[2] for r in received]), device=device),
                           next_inputs, torch.cat([r[1] for r in received]))
            acted = following
            if not more:
                break
        return waited

    @property
    def stop_warmup_active(self) -> bool:
        """Whether this update is in the stop warm-up (the policy cannot STOP; the trainer does on view points)."""
        return self.steps < self.config.stop_warmup

    def train_update(self) -> dict:
        """Collect one rollout and apply one PPO update; the update's metrics record."""
        warming = self.stop_warmup_active
        self.policy.can_stop = self._policy_can_stop and not warming
        started = time.perf_counter()
        timing = {"env_seconds": 0.0, "act_seconds": 0.0, "env_busy_seconds": 0.0}
        ended = self.collect_rollout(timing)
        collected = self.storage.steps * self.storage.num_envs
        update_start = time.perf_counter()
        losses = self.ppo.update(self.storage, self.rng)
        timing["update_seconds"] = time.perf_counter() - update_start
        self.storage.next_rollout(self.hidden)
        per_worker = self.workers.gather({"steps": collected, "ended": ended})
        steps = sum(part["steps"] for part in per_worker)
        ended = [episode for part in per_worker for episode in part["ended"]]
        elapsed = time.perf_counter() - started
        self.update += 1
        self.steps += steps
        self.episodes += len(ended)
        self.wall_seconds += elapsed
        record = {"kind": "train", "update": self.update, "steps": self.steps, "episodes": self.episodes,
                  "steps_per_second": steps / elapsed, "wall_seconds": round(self.wall_seconds, 3),
                  "update_episodes": len(ended), "stop_warmup": warming, **losses,
                  **{name: _mean([e[name] for e in ended]) for name in (*EPISODE_METRICS, "reward")},
                  **{name: round(seconds, 4) for name, seconds in timing.items()}}
        return record

    # --- validation ----------------------------------------------------------------------------
    def validate(self) -> dict:
        """Evaluate the current policy on the task's val split (sharded over the workers), as it would be
        evaluated: with its own STOP even during a stop warm-up."""
        config = self.config
        if self._val_runtime is None:
            self._val_runtime = TaskRuntime(config.task, split="val", episode_count=config.val_episodes)
        runtime = self._val_runtime
        mine = runtime.episodes[self.workers.rank :: self.workers.world_size]
        records: list[dict] = []
        agent = self.agent_class.from_policy(self.policy, training_steps=self.steps,
                                             observation_keys=self.observation_keys)
        warm_can_stop, self.policy.can_stop = self.policy.can_stop, self._policy_can_stop  # as evaluated
        try:
            if mine:
                run_episodes(agent, runtime, mine, config.seed, self._perfect_stopping,
                             min(config.num_envs, len(mine)), records.append)
        finally:
            self.policy.can_stop = warm_can_stop
        records = [r for part in self.workers.gather(records) for r in part]
        return {"kind": "val", "update": self.update, "steps": self.steps, "val_episodes": len(records),
                **{f"val_{name}": _mean([r[name] for r in records]) for name in EPISODE_METRICS}}

    # --- the loop ------------------------------------------------------------------------------
    def _write(self, record: dict) -> None:
        with open(self.run_dir / METRICS_FILE, "a") as metrics:
            metrics.write(json.dumps(record) + "\n")

    def _save(self, best: bool = False) -> None:
        payload = self.checkpoint()
        if self.workers.is_main:
            checkpoints.save_checkpoint(self.run_dir / CHECKPOINT_NAME, payload)
            if best:
                checkpoints.save_checkpoint(self.run_dir / BEST_NAME, payload)

    def run(self, on_record: Callable[[dict], None] | None = None) -> dict:
        """Train until ``config.steps``; ``on_record`` gets every train and val record. The last train record."""
        config = self.config
        record: dict = {}
        if self.steps >= config.steps:
            return record
        self.start_envs()
        try:
            while self.steps < config.steps:
                records = [self.train_update()]
                record = records[0]
                last = self.steps >= config.steps
                best = False
                if config.val_every and (self.update % config.val_every == 0 or last):
                    records.append(self.validate())
                    spl = records[-1]["val_spl"]
                    # On a tie the later, longer-trained policy becomes the best one.
                    best = spl is not None and (math.isnan(self.best_val_spl) or spl >= self.best_val_spl)
                    self.best_val_spl = spl if best else self.best_val_spl
                for each in records:
                    if self.workers.is_main:
                        self._write(each)
                    if on_record is not None:
                        on_record(each)
                if self.update % config.checkpoint_every == 0 or last or best:
                    self._save(best)
        finally:
            self.env.close()
        return record
