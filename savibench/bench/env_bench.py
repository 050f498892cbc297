"""Benchmark: env steps per second with random actions, single env and batched vector env.

Two episode mixes: the ``unheard`` task's episodes as they are (the sound lasts ~15 s, so most steps
of a long episode are silent), and the same episodes with the sound on for every step. Random
actions never STOP, so episodes end by truncation at 500 steps and are restarted (autoreset), as in
training. The mix is timed over whole episodes (a multiple of 500 steps), so its sounding share is
the task's own; the all-sounding case is timed for a fixed number of steps.
"""

from __future__ import annotations

import cProfile
import dataclasses
import pstats
import resource
import time

import numpy as np

from savibench.envs.audionav import SemanticAudioNavEnv
from savibench.envs.runtime import TaskRuntime
from savibench.envs.vector import BatchedAudioNavEnv


def _runtime(sounding: bool, episodes: int) -> TaskRuntime:
    runtime = TaskRuntime("unheard")
    chosen = runtime.episodes[:episodes]
    if sounding:
        chosen = [dataclasses.replace(e, duration=500) for e in chosen]
    return TaskRuntime("unheard", episodes=chosen)


def _time_single(runtime: TaskRuntime, steps: int, rng: np.random.Generator) -> float:
    env = SemanticAudioNavEnv(runtime=runtime)
    env.reset(seed=0)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(1, 4)))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def _time_vector(runtime: TaskRuntime, num_envs: int, steps: int, rng: np.random.Generator,
                 profile: cProfile.Profile | None = None) -> float:
    env = BatchedAudioNavEnv(num_envs=num_envs, runtime=runtime)
    env.reset(seed=0)
    if profile:
        profile.enable()
    start = time.perf_counter()
    for _ in range(steps):
        env.step(rng.integers(1, 4, size=num_envs))
    elapsed = time.perf_counter() - start
    if profile:
        profile.disable()
    return steps * num_envs / elapsed


def run_env_bench(num_envs: int = 64, sounding_steps: int = 640, episodes: int = 200) -> dict:
    """Steps/s for single and vector env in both mixes, peak memory, and the vector profile's top entries."""
    rng = np.random.default_rng(0)
    rows = {}
    profiles = {}
    max_steps = TaskRuntime("unheard").task.max_steps
    for mix in ("mix", "sounding"):
        runtime = _runtime(mix == "sounding", episodes)
        _time_vector(runtime, num_envs, 2, rng)  # warm scenes, acoustics, clip caches
        single_steps = 4 * max_steps if mix == "mix" else sounding_steps
        rows[f"single_{mix}"] = _time_single(runtime, single_steps, rng)
        vector_steps = max_steps if mix == "mix" else max(2, sounding_steps // num_envs)
        profiles[mix] = cProfile.Profile()
        rows[f"vector_{mix}"] = _time_vector(runtime, num_envs, vector_steps, rng, profiles[mix])
    rows["peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows["num_envs"] = num_envs
    rows["top"] = {mix: _top(p) for mix, p in profiles.items()}
    return rows


def _top(profile: cProfile.Profile, count: int = 6) -> list[tuple[str, float]]:
    """The functions with the most own time (name, share of the total)."""
    stats = pstats.Stats(profile)
    total = sum(v[2] for v in stats.stats.values()) or 1.0
    ranked = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:count]
    return [(f"{_short_path(k[0])}:{k[2]}", v[2] / total) for k, v in ranked]


def _short_path(filename: str) -> str:
    return "/".join(filename.replace("\\", "/").split("/")[-2:])
