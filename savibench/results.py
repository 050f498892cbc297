"""The public results-file format (JSON), versioned by ``schema_version``.

A results file says what produced every number in it::

    {
      "schema_version": 1,
      "savibench_version": "0.1.0",
      "agent": {"name", "version", "distribution", "checkpoint", "checkpoint_sha256",
                 "checkpoint_shipped"},
      "task": "unheard", "task_file_sha256": "...", "split": "test", "preset": "cpu",
      "dataset": {"episodes_hash", "num_task_episodes", "sound_bank", "sound_bank_hash"},
      "simulator": {"generator_version", "acoustics_version", "ray_backend"},
      "seed": 0, "perfect_stopping": false, "privileged_keys": [],
      "ablated_observations": [],           optional; observations zeroed for an ablation (never on a
                                            leaderboard)
      "budget": {"training_steps": null},   learned agents add training_task, _preset, _seed,
                                            _wall_seconds, _workers, _stop_warmup
      "hardware": {"machine", "processor", "cpus", "python"},
      "date": "2026-12-13T10:00:00+00:00", "wall_seconds": 42.0,
      "complete": true,
      "aggregate": {"success": {"mean", "ci_low", "ci_high"}, "spl": ..., "sna": ..., "dtg": ..., "sws": ...,
                    "normalized_dtg": ..., "silence_ratio": ...},
      "episodes": [{"episode_id", "scene_id", "actions": [..], "success", "spl", "sna", "dtg", "sws",
                    "normalized_dtg", "silence_ratio", "agent_stats" (optional: the agent's own counts)}, ...]
    }

Metrics are fractions (Success 0.25 is 25 %); DTG is in metres. Intervals are 95 % bootstraps
clustered by scene. Files are written atomically.
"""

from __future__ import annotations

import json
from pathlib import Path

from savibench.errors import SavibenchError
from savibench.metrics import EPISODE_METRICS, METRICS
from savibench.sim.cache import atomic_write_bytes

SCHEMA_VERSION = 1
REQUIRED_KEYS = ("schema_version", "agent", "task", "split", "preset", "dataset", "simulator", "seed",
                 "perfect_stopping", "privileged_keys", "budget", "date", "complete", "aggregate", "episodes")
EPISODE_KEYS = ("episode_id", "scene_id", "actions", *EPISODE_METRICS)


def save_results(path: Path, results: dict) -> None:
    """Write a results file atomically."""
    atomic_write_bytes(Path(path), (json.dumps(results, indent=1) + "\n").encode())


def load_results(path: Path) -> dict:
    """Read and validate a results file, with one-line errors naming the file and key."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise SavibenchError(f"results file {path} does not exist.") from None
    except (OSError, ValueError) as exc:
        raise SavibenchError(f"results file {path} is not JSON ({exc}).") from None
    validate_results(data, str(path))
    return data


def validate_results(data: dict, source: str = "results") -> None:
    """Check a results dict against schema version 1."""
    if not isinstance(data, dict):
        raise SavibenchError(f"{source}: not a results object.")
    version = data.get("schema_version")
    if version != SCHEMA_VERSION:
        raise SavibenchError(f"{source}: schema_version is {version!r}; this savibench reads version "
                             f"{SCHEMA_VERSION}. Re-run the evaluation with this version.")
    for key in REQUIRED_KEYS:
        if key not in data:
            raise SavibenchError(f"{source}: missing key {key!r}.")
    for metric in METRICS:
        agg = data["aggregate"].get(metric)
        if not isinstance(agg, dict) or not {"mean", "ci_low", "ci_high"} <= set(agg):
            raise SavibenchError(f"{source}: aggregate.{metric} must have mean, ci_low and ci_high.")
    for k, episode in enumerate(data["episodes"]):
        for key in EPISODE_KEYS:
            if key not in episode:
                raise SavibenchError(f"{source}: episodes[{k}] lacks {key!r}.")
        if not all(isinstance(a, int) and 0 <= a <= 3 for a in episode["actions"]):
            raise SavibenchError(f"{source}: episodes[{k}].actions must be integers in 0..3.")
