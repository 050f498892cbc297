"""Benchmark: env steps per second with random actions, single env and batched vector env.

Two episode mixes: the ``unheard`` task's episodes as they are (the sound lasts ~15 s, so most steps
of a long episode are silent), and the same episodes with the sound on for every step. Random
actions never STOP, so episodes end by truncation at 500 steps and are restarted (autoreset), as in
training. The mix is timed over whole episodes (a multiple of 500 steps), so its sounding share is
the task's own; the all-sounding case is timed for a fixed number of steps. The vector env is timed without the
profiler (whose overhead falls unevenly on many small calls), as the median of a few rounds, and
profiled in a separate run of the same length to say where the time goes.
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


def _time_single(runtime: TaskRuntime, steps: int, rng: np.random.Generator) -> tuple[float, float]:
    """Steps per second of wall time and of CPU time of the single env."""
    env = SemanticAudioNavEnv(runtime=runtime)
    env.reset(seed=0)
    start, start_cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(int(rng.integers(1, 4)))
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start), steps / (time.process_time() - start_cpu)


def _time_vector(runtime: TaskRuntime, num_envs: int, steps: int, rng: np.random.Generator,
                 rounds: int = 1, profile: cProfile.Profile | None = None) -> tuple[float, float]:
    """Median steps per second of wall time and per second of this process's CPU time, of a fresh
    vector env over ``rounds`` runs of ``steps`` steps (one run, profiled, with ``profile``)."""
    env = BatchedAudioNavEnv(num_envs=num_envs, runtime=runtime)
    env.reset(seed=0)
    wall, cpu = [], []
    for _ in range(rounds):
        if profile:
            profile.enable()
        start, start_cpu = time.perf_counter(), time.process_time()
        for _ in range(steps):
            env.step(rng.integers(1, 4, size=num_envs))
        wall.append(steps * num_envs / (time.perf_counter() - start))
        cpu.append(steps * num_envs / (time.process_time() - start_cpu))
        if profile:
            profile.disable()
    return float(np.median(wall)), float(np.median(cpu))


def run_env_bench(num_envs: int = 64, sounding_steps: int = 640, episodes: int = 200, rounds: int = 3) -> dict:
    """Steps/s for single and vector env in both mixes, peak memory, and where the vector env's time goes.

    ``*_cpu`` are steps per second of CPU time: on a shared machine, what one core of its own would
    give (all work runs on one thread). ``top`` holds the functions with the most own time per mix;
    ``stages`` the shares of the sounding step's stages (acoustics: the RIRs; convolution: the
    received windows without the acoustics; spectrogram; the rest of the env step).
    """
    rng = np.random.default_rng(0)
    rows = {}
    profiles = {}
    max_steps = TaskRuntime("unheard").task.max_steps
    for mix in ("mix", "sounding"):
        runtime = _runtime(mix == "sounding", episodes)
        _time_vector(runtime, num_envs, 2, rng)  # warm scenes, acoustics, clip caches
        single_steps = 4 * max_steps if mix == "mix" else sounding_steps
        rows[f"single_{mix}"], rows[f"single_{mix}_cpu"] = _time_single(runtime, single_steps, rng)
        vector_steps = max_steps if mix == "mix" else max(2, sounding_steps // num_envs)
        rows[f"vector_{mix}"], rows[f"vector_{mix}_cpu"] = _time_vector(runtime, num_envs, vector_steps, rng, rounds)
        profiles[mix] = cProfile.Profile()
        _time_vector(runtime, num_envs, vector_steps, rng, profile=profiles[mix])
    rows["peak_memory_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows["num_envs"] = num_envs
    rows["top"] = {mix: _top(p) for mix, p in profiles.items()}
    rows["stages"] = _stages(profiles["sounding"])
    return rows


_STAGES = {  # (module path suffix, function) whose cumulative time is a stage of the sounding step
    "acoustics": ("envs/runtime.py", "rirs"),
    "received": ("sim/audio.py", "received"),
    "spectrogram": ("sim/audio.py", "spectrogram"),
}


def _stages(profile: cProfile.Profile) -> dict[str, float]:
    """Shares of the profiled time: acoustics, convolution (received windows less the acoustics),
    spectrogram and the rest of the env step."""
    stats = pstats.Stats(profile)
    total = sum(v[2] for v in stats.stats.values()) or 1.0
    cumulative = dict.fromkeys(_STAGES, 0.0)
    for (filename, _, function), (_, _, _, seconds, _) in stats.stats.items():
        for stage, (suffix, name) in _STAGES.items():
            if function == name and filename.replace("\\", "/").endswith(suffix):
                cumulative[stage] += seconds
    shares = {"acoustics": cumulative["acoustics"], "convolution": cumulative["received"] - cumulative["acoustics"],
              "spectrogram": cumulative["spectrogram"]}
    shares["env and rest"] = total - sum(shares.values())
    return {stage: seconds / total for stage, seconds in shares.items()}


def _top(profile: cProfile.Profile, count: int = 6) -> list[tuple[str, float]]:
    """The functions with the most own time (name, share of the total)."""
    stats = pstats.Stats(profile)
    total = sum(v[2] for v in stats.stats.values()) or 1.0
    ranked = sorted(stats.stats.items(), key=lambda kv: kv[1][2], reverse=True)[:count]
    return [(f"{_short_path(k[0])}:{k[2]}", v[2] / total) for k, v in ranked]


def _short_path(filename: str) -> str:
    return "/".join(filename.replace("\\", "/").split("/")[-2:])
