"""Benchmark: end-to-end training throughput (env + rollout + PPO update) of a learning agent.

It runs real training updates on the task's train split in a scratch run directory, after warm-up
updates that load scenes and fill the acoustic caches, and reports: env steps per second over whole
updates; the share of time the learner waits for the env worker, spends in the policy during the
rollout and in the PPO update, and how busy the env worker is (it overlaps with the policy); peak
memory; the FLOPs the policy spends per env step (rollout forward plus the update's forward and
backward passes, counted with ``torch.utils.flop_counter.FlopCounterMode``), and what that amounts
to in GFLOP/s against a measured matmul peak on the same threads. A two-stage agent (SAVi, SMT+Audio) is timed
in one of its stages, stage 2 (memory 150, encoders frozen) by default.

For an agent that acts through multi-step options (AV-WaN's waypoints) it also reports policy decisions per
second beside env steps per second, and, when its agent counts one, the *temporal gap*: the share of sounding
env steps on which the policy was not asked, over ``gap_episodes`` val episodes played with the benchmarked
policy (early in training: a near-random policy's waypoints).
"""

from __future__ import annotations

import cProfile
import pstats
import resource
import tempfile
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from savibench.agents import get_plugin
from savibench.envs.runtime import TaskRuntime
from savibench.errors import SavibenchError
from savibench.evaluate import run_episodes, temporal_gap
from savibench.train.scene_memory import STAGE_MEMORY
from savibench.train.trainer import TrainConfig, Trainer

MATMUL_SIZE = 2048


def matmul_peak_gflops(threads: int, repeats: int = 8) -> float:
    """Measured float32 GFLOP/s of a large square ``torch.matmul`` on ``threads`` threads (best of the repeats)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    a, b = torch.randn(MATMUL_SIZE, MATMUL_SIZE), torch.randn(MATMUL_SIZE, MATMUL_SIZE)
    torch.matmul(a, b)
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        torch.matmul(a, b)
        best = min(best, time.perf_counter() - start)
    torch.set_num_threads(previous)
    return 2 * MATMUL_SIZE**3 / best / 1e9


def stage_settings(agent: str, stage: int | None, memory_size: int | None = None) -> tuple[int | None, dict]:
    """The stage a two-stage agent (one declaring ``stage_two_freeze``) is timed in (default 2) and its training
    settings: stage 1 remembers 1 step and trains everything, stage 2 remembers 150 with the declared parts
    frozen; ``memory_size`` replaces the stage's (stage 2 with memory 1 times the frozen encoders without the
    memory). (None, {}) for other agents; a stage or memory size for them is refused in one line."""
    agent_class = get_plugin(agent).load()
    if not hasattr(agent_class, "stage_two_freeze"):
        if stage is not None or memory_size is not None:
            raise SavibenchError(f"agent {agent!r} trains in one stage without a scene memory; leave --stage and "
                                 "--memory-size out.")
        return None, {}
    stage = 2 if stage is None else stage
    if stage not in STAGE_MEMORY:
        raise SavibenchError(f"--stage {stage} is not a stage; give 1 or 2.")
    if memory_size is not None and memory_size < 1:
        raise SavibenchError(f"--memory-size {memory_size} holds no step; give 1 or more.")
    freeze = tuple(agent_class.stage_two_freeze) if stage == 2 else ()
    return stage, {"memory_size": memory_size or STAGE_MEMORY[stage], "freeze": freeze}


def run_train_bench(agent: str = "chen", preset: str = "cpu", num_envs: int | None = None, episodes: int = 4,
                    updates: int = 3, warmup: int = 2, threads: int = 2, task: str = "unheard",
                    stage: int | None = None, gap_episodes: int = 2, memory_size: int | None = None) -> dict:
    """Time ``updates`` training updates after ``warmup`` ones (in ``stage`` of a two-stage agent, with its
    memory or ``memory_size``); see the module docstring for the figures."""
    torch.set_num_threads(threads)
    stage, settings = stage_settings(agent, stage, memory_size)
    with tempfile.TemporaryDirectory(prefix="savibench-train-bench-") as run_dir:
        config = TrainConfig(agent=agent, task=task, preset=preset, num_envs=num_envs, episodes=episodes,
                             val_every=0, steps=10**12, **settings)
        trainer = Trainer(config, run_dir)
        trainer.start_envs()
        for _ in range(warmup):
            trainer.train_update()
        records, elapsed, steps_before = [], 0.0, trainer.steps
        for _ in range(updates):
            start = time.perf_counter()
            records.append(trainer.train_update())
            elapsed += time.perf_counter() - start
        steps = trainer.steps - steps_before
        decisions = sum(r["decisions"] for r in records) if "decisions" in records[0] else None
        counted_from = trainer.steps
        with FlopCounterMode(display=False) as counter:
            trainer.train_update()
        flops_per_step = counter.get_total_flops() / (trainer.steps - counted_from)
        profile = cProfile.Profile()
        profile.enable()
        trainer.train_update()
        profile.disable()
        trainer.env.close()
        memory = {"peak_memory_mb": _peak_memory_mb(resource.RUSAGE_SELF),
                  "worker_peak_memory_mb": _peak_memory_mb(resource.RUSAGE_CHILDREN)}
        gap = _temporal_gap(trainer, gap_episodes) if decisions is not None else None
    steps_per_second = steps / elapsed
    shares = {name: sum(r[f"{name}_seconds"] for r in records) / elapsed
              for name in ("env", "act", "update", "env_busy")}
    peak = matmul_peak_gflops(threads)
    achieved = flops_per_step * steps_per_second / 1e9
    return {"agent": agent, "stage": stage, "memory_size": settings.get("memory_size"), "preset": preset,
            "num_envs": trainer.config.num_envs, "episodes": episodes,
            "threads": threads,
            "rollout_steps": trainer.config.ppo.rollout_steps, "steps_per_second": steps_per_second,
            "decisions_per_second": None if decisions is None else decisions / elapsed, "temporal_gap": gap,
            "gap_episodes": gap_episodes,
            "shares": shares, **memory,
            "flops_per_step": flops_per_step, "achieved_gflops": achieved, "matmul_peak_gflops": peak,
            "policy_gflops": achieved / max(shares["act"] + shares["update"], 1e-9),
            "parameters": sum(p.numel() for p in trainer.policy.parameters()), "top": _top(profile)}


def _temporal_gap(trainer: Trainer, episodes: int) -> float | None:
    """The share of sounding env steps on which the trained policy was not asked, over ``episodes`` val episodes
    (None if the agent does not count it or nothing sounded)."""
    agent = trainer.agent_class.from_policy(trainer.policy, observation_keys=trainer.observation_keys)
    if not hasattr(agent, "episode_stats") or episodes < 1:
        return None
    runtime = TaskRuntime(trainer.config.task, split="val", episode_count=episodes)
    records: list[dict] = []
    run_episodes(agent, runtime, runtime.episodes, trainer.config.seed, False, episodes, records.append)
    return temporal_gap(records)


def _peak_memory_mb(who: int) -> float:
    """Peak resident memory in MB of this process (RUSAGE_SELF) or of its largest finished child (RUSAGE_CHILDREN:
    the env worker, counting the pages it shares with the learner since the fork)."""
    return resource.getrusage(who).ru_maxrss / 1024


def _top(profile: cProfile.Profile, count: int = 8) -> list[tuple[str, float]]:
    """The functions with the most own time during one profiled update (name, share of the total)."""
    stats = pstats.Stats(profile)
    total = sum(entry[2] for entry in stats.stats.values()) or 1.0
    ranked = sorted(stats.stats.items(), key=lambda item: item[1][2], reverse=True)[:count]
    return [(f"{func[2]} ({func[0].rsplit('/', 1)[-1]}:{func[1]})", own / total)
            for func, (_, _, own, _, _) in ranked]
