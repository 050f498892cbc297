"""The training loop: batched env -> rollout -> PPO update, with metrics, validation and checkpoints.

One process is the default; under ``torchrun --nproc_per_node=P`` every process is a DD-PPO worker
with its own envs (see :mod:`savibench.train.distributed`) and rank 0 writes the run directory
(:mod:`savibench.train.run_dir`; the checkpoint is rewritten every ``checkpoint_every`` updates).

The policy may be any :class:`~savibench.train.policy.ActorCritic` (a GRU's state or a memory), add
auxiliary losses, parameter groups and rollout objectives, and learn from training-only labels: the
agent's ``label_keys`` (privileged facts such as ``goal_vector`` or ``category``) are stored with the
rollout for its losses and never reach its inputs. A run can start from another run's weights with
some parts re-initialised and some frozen (:mod:`savibench.train.stages`), and an agent that acts
through multi-step options trains on decision steps (:mod:`savibench.train.options`), its budget in
env steps.

Training uses the task's *train* split (train scenes, the train third of every clip) and validates
on its *val* split. Resuming restores the policy, the optimiser, every worker's random generators
and the counters of the last checkpoint; the envs then restart with episodes drawn from a seed
derived from (seed, rank, update, env group), so a resumed run is deterministic given its checkpoint, although
the episodes that were running at the kill are not continued.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from savibench.agents import check_label_keys, get_plugin
from savibench.envs.pipeline import EnvGroups
from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError, unknown
from savibench.evaluate import run_episodes
from savibench.tasks import Task, load_task
from savibench.train import checkpoint as checkpoints
from savibench.train.collector import ENV_GROUPS, EPISODE_METRICS, EnvSpec, RolloutCollector
from savibench.train.distributed import Workers
from savibench.train.policy import policy_options
from savibench.train.ppo import LOSS_NAMES, PPO, PPOConfig
from savibench.train.rollout import RolloutStorage
from savibench.train.run_dir import RunDirectory
from savibench.train.stages import freeze_parts, init_policy, stage_record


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
    init_from: str | None = None  # a checkpoint whose weights the policy starts from (an earlier stage)
    freeze: tuple[str, ...] = ()  # policy parts whose parameters do not train
    reinit: tuple[str, ...] = ()  # policy parts left freshly initialised when starting --init-from
    memory_size: int | None = None  # a memory policy's s_M (None: the agent's default; SAVi's stage 1 uses 1)
    ablation: str | None = None  # a named variant of the agent (SAVi's ablations), recorded with the run
    category_checkpoint: str | None = None  # SAVi's pretrained category predictor (None: the shipped one)

    def resolved(self, preset: TrainPreset | None = None) -> TrainConfig:
        """This configuration with the defaults of ``preset`` (default: the training preset's) filled in, checked."""
        if self.preset not in TRAIN_PRESETS:
            raise unknown("training preset", self.preset, TRAIN_PRESETS)
        preset = preset or TRAIN_PRESETS[self.preset]
        config = dataclasses.replace(
            self, steps=self.steps if self.steps is not None else preset.steps,
            num_envs=self.num_envs or preset.num_envs,
            val_every=self.val_every if self.val_every is not None else preset.val_every,
            val_episodes=self.val_episodes or preset.val_episodes, ppo=self.ppo or preset.ppo)
        if config.num_envs < config.ppo.num_minibatches:
            raise SavibenchError(f"--envs {config.num_envs} is too few: PPO splits the envs into "
                                 f"{config.ppo.num_minibatches} minibatches; use at least that many.")
        if config.memory_size is not None and config.memory_size < 1:
            raise SavibenchError(f"--memory-size {config.memory_size} must be at least 1.")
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
        return cls(**{**data, "ppo": PPOConfig(**data["ppo"]) if data.get("ppo") else None,
                      **{key: tuple(data.get(key) or ()) for key in ("freeze", "reinit")}})


def agent_train_preset(agent_class: type, preset: str) -> TrainPreset:
    """Training preset ``preset`` as ``agent_class`` trains with it: an agent with a ``train_preset(preset,
    defaults)`` classmethod returns its own budget, envs or PPO settings (AV-WaN's PPO differs from SAVi's)."""
    if preset not in TRAIN_PRESETS:
        raise unknown("training preset", preset, TRAIN_PRESETS)
    adjust = getattr(agent_class, "train_preset", None)
    return TRAIN_PRESETS[preset] if adjust is None else adjust(preset, TRAIN_PRESETS[preset])


def trainable_agent(name: str, task: Task, ablation: str | None = None) -> tuple[type, tuple[str, ...]]:
    """The class of learning agent ``name`` (of its ``ablation``, if any) and the observation keys its policy reads
    on ``task`` (its ``observation_keys_for`` the task's, else its declared ones); one-line errors for an agent
    that does not train, has no such ablation or needs an observation the task does not give."""
    agent_class = get_plugin(name).load()
    if not getattr(agent_class, "trains", False):
        raise SavibenchError(f"agent {name!r} does not train (its class has trains = False); "
                             "choose a learning agent, e.g. chen or objectgoal.")
    if ablation is not None:
        if not hasattr(agent_class, "with_ablation"):
            raise SavibenchError(f"agent {name!r} has no ablations; leave --ablation out (savi has them).")
        agent_class = agent_class.with_ablation(ablation)
    task.require_observations(agent_class.observation_keys, f"agent {name!r}")
    check_label_keys(agent_class)
    keys_for = getattr(agent_class, "observation_keys_for", None)
    return agent_class, tuple(keys_for(task.observations) if keys_for else agent_class.observation_keys)


def _derived_seed(*parts: int) -> int:
    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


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
        self.run_dir = RunDirectory(run_dir)
        task = load_task(config.task)
        self.agent_class, self.observation_keys = trainable_agent(config.agent, task, config.ablation)
        self.label_keys = check_label_keys(self.agent_class)
        self.task_name = task.name
        wanted = {"agent": config.agent, "task": self.task_name, "preset": config.preset}
        saved_config, saved = self.workers.from_main(
            lambda: self.run_dir.open(wanted, self.workers.world_size, resume))
        if saved is not None:  # a resumed policy reads what it was built for (checkpoints before keys: the agent's)
            self.observation_keys = tuple(saved.get("observation_keys") or self.agent_class.observation_keys)
        if saved_config is not None:
            steps = config.steps if config.steps is not None else saved_config["steps"]
            config = dataclasses.replace(TrainConfig.from_dict(saved_config), steps=steps)
        self.config = config.resolved(agent_train_preset(self.agent_class, config.preset))
        self.policy, self.stages = self._build_policy(saved)
        self.workers.broadcast_parameters(self.policy)
        sync = self.workers.average_gradients if self.workers.distributed else None
        self.ppo = PPO(self.policy, self.config.ppo, sync_gradients=sync)
        self._policy_can_stop = self.policy.can_stop
        self._perfect_stopping = bool(getattr(self.agent_class, "perfect_stopping", False))
        self._options = getattr(self.agent_class, "option_controller", None) is not None
        self._check_overrides()
        rank = self.workers.rank
        self.rng = np.random.default_rng([self.config.seed, rank, 2])
        self.sampler = torch.Generator(self.config.device).manual_seed(_derived_seed(self.config.seed, rank, 1))
        config = self.config
        spec = EnvSpec(config.task, "train", config.episodes, config.agent, config.preset, self.observation_keys,
                       config.num_envs)
        self.collector = RolloutCollector(self.policy, spec, config.ppo.rollout_steps, self.agent_class,
                                          config.device, self.sampler, self.workers)
        self.update = self.steps = self.episodes = 0
        self.wall_seconds = 0.0
        self.best_val_spl = math.nan
        if saved is not None:
            self._restore(saved)
        elif saved_config is None and self.workers.is_main:
            self.run_dir.write_header(self._run_header())
        self._val_runtime: TaskRuntime | None = None

    def _build_policy(self, saved: dict | None) -> tuple[torch.nn.Module, list[dict]]:
        """The fresh policy (seeded), started from ``init_from`` on a new run, its ``freeze`` parts frozen; and
        the stages behind it."""
        config = self.config
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            policy = self.agent_class.build_policy(config.preset, self.observation_keys, **policy_options(
                config.memory_size, config.ablation, config.category_checkpoint))
        stages: list[dict] = list(saved.get("stages") or []) if saved is not None else []
        if config.init_from and saved is None:
            payload = init_policy(policy, config.init_from, config.agent, config.preset, config.reinit)
            stages = stage_record(config.init_from, payload, config.freeze, config.reinit)
        elif config.reinit and not config.init_from:
            raise SavibenchError("--reinit only applies with --init-from (a fresh run is all freshly initialised).")
        freeze_parts(policy, config.freeze)
        return policy.to(config.device), stages

    def _check_overrides(self) -> None:
        if self.config.stop_warmup and self._perfect_stopping:
            raise SavibenchError(f"--stop-warmup does nothing for agent {self.config.agent!r}: it trains with perfect "
                                 "stopping throughout; leave the option out.")
        if self._options and (self.config.stop_warmup or self._perfect_stopping):
            raise SavibenchError(f"agent {self.config.agent!r} acts through options, which neither perfect stopping "
                                 "nor --stop-warmup can override step by step; leave them out.")

    # --- run directory ---------------------------------------------------------------------
    def _run_header(self) -> dict:
        return {"agent": self.config.agent, "agent_version": str(self.agent_class.version), "task": self.task_name,
                "preset": self.config.preset, "world_size": self.workers.world_size,
                "observation_keys": list(self.observation_keys), "label_keys": list(self.label_keys),
                "stages": self.stages, "config": self.config.to_dict()}

    def _restore(self, saved: dict) -> None:
        self.policy.load_state_dict(saved["policy"])
        self.ppo.load_state_dict({"ppo": saved["optimizer"], "objectives": saved.get("objective_optimizers") or {}})
        state = saved["rng"][self.workers.rank]
        self.rng.bit_generator.state = state["numpy"]
        self.sampler.set_state(state["torch"])
        self.update, self.steps, self.episodes = saved["update"], saved["steps"], saved["episodes"]
        self.wall_seconds = saved["wall_seconds"]
        self.best_val_spl = saved["best_val_spl"]
        if self.workers.is_main:
            self.run_dir.truncate_metrics(self.update)

    def checkpoint(self) -> dict:
        """A snapshot of everything a resume needs, as weights_only-loadable data (collective under DD-PPO)."""
        rng = self.workers.gather({"numpy": self.rng.bit_generator.state, "torch": self.sampler.get_state()})
        return {"format": checkpoints.FORMAT, "format_version": checkpoints.FORMAT_VERSION, "agent": self.config.agent,
                "agent_version": str(self.agent_class.version), "task": self.task_name, "preset": self.config.preset,
                "config": self.config.to_dict(), "observation_keys": list(self.observation_keys),
                "label_keys": list(self.label_keys), "stages": self.stages,
                "update": self.update, "steps": self.steps,
                "episodes": self.episodes, "wall_seconds": self.wall_seconds,
                "world_size": self.workers.world_size,
                "policy": {k: v.detach().cpu().clone() for k, v in self.policy.state_dict().items()},
                **self._optimizer_states(), "rng": rng,
                "best_val_spl": self.best_val_spl}

    def _optimizer_states(self) -> dict:
        """PPO's optimiser state under ``optimizer`` (as checkpoints always had it), the rollout objectives'
        under ``objective_optimizers``."""
        states = copy.deepcopy(self.ppo.state_dict())
        return {"optimizer": states["ppo"], "objective_optimizers": states["objectives"]}

    # --- envs and rollouts -------------------------------------------------------------------
    def start_envs(self) -> None:
        """Build the train-split envs and start their episodes (``run`` does it; call it before ``train_update``)."""
        self.collector.start([self.env_seed(g) for g in range(ENV_GROUPS)])

    @property
    def storage(self) -> RolloutStorage:
        return self.collector.storage

    @property
    def groups(self) -> list[slice]:
        return self.collector.groups

    @property
    def env(self) -> EnvGroups | None:
        return self.collector.env

    def env_seed(self, group: int) -> int:
        """The seed env group ``group`` is reset with when the envs start (at this update, on this rank)."""
        return _derived_seed(self.config.seed, self.workers.rank, self.update, group)

    def collect_rollout(self, timing: dict | None = None) -> list[dict]:
        """Fill the rollout storage (:class:`~savibench.train.collector.RolloutCollector`) and compute its
        returns; the metrics of the episodes that ended in it."""
        ended = self.collector.collect(self.update, self._perfect_stopping or self.stop_warmup_active, timing)
        inputs, masks = self.storage.current()
        self.storage.compute_returns(self.policy.value(inputs, self.collector.state, masks), self.config.ppo.gamma,
                                     self.config.ppo.gae_lambda)
        return ended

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
        self.ppo.anneal(self.steps / self.config.steps)
        ended = self.collect_rollout(timing)
        collected, decisions = self.collector.collected, self.storage.steps * self.storage.num_envs
        update_start = time.perf_counter()
        losses = self.ppo.update(self.storage, self.rng)
        timing["update_seconds"] = time.perf_counter() - update_start
        self.storage.next_rollout(self.collector.state)
        per_worker = self.workers.gather({"steps": collected, "decisions": decisions, "ended": ended})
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
        auxiliary = sorted(set(losses) - set(LOSS_NAMES))
        if auxiliary:
            record["auxiliary_losses"] = auxiliary
        if self._options:
            record["decisions"] = sum(part["decisions"] for part in per_worker)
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
    def _save(self, best: bool = False) -> None:
        payload = self.checkpoint()
        if self.workers.is_main:
            self.run_dir.save(payload, best)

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
                        self.run_dir.append(each)
                    if on_record is not None:
                        on_record(each)
                if self.update % config.checkpoint_every == 0 or last or best:
                    self._save(best)
        finally:
            self.collector.close()
        return record
