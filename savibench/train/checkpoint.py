"""Training checkpoints: one file with everything needed to resume a run or to evaluate its policy.

A checkpoint is a dict of tensors, numbers, strings, lists and dicts only, so it loads with
``torch.load(weights_only=True)`` and never runs code from the file. It is written atomically
(temporary file + rename), so a kill during a write leaves the previous checkpoint intact::

    format, format_version      "savibench-train-checkpoint", 1
    agent, agent_version        the agent plugin it trains
    task, preset                task name, training preset (network widths)
    config                      the resolved TrainConfig as a dict
    observation_keys            the observations the policy reads (absent in early checkpoints: the agent's)
    update, steps, episodes     counters after the update it was written at
    wall_seconds, world_size    training time so far, number of DD-PPO workers
    label_keys                  training-only labels its losses read (absent or [] for none)
    stages                      earlier stages it started from (--init-from): steps, task, checkpoint hash
    policy, optimizer           state dicts (optimizer: PPO's)
    objective_optimizers        the rollout objectives' optimiser states, by name
    rng                         per worker: numpy bit-generator state, torch sampling generator state
    best_val_spl                best validation SPL so far (NaN before the first validation)

:func:`export_weights` writes the shippable form: the same header and the policy in float16,
without optimizer and generator state (``"exported": True``); it evaluates but cannot resume.
"""

from __future__ import annotations

import io
from pathlib import Path

import torch

from savibench.errors import SavibenchError
from savibench.sim.cache import atomic_write_bytes
from savibench.train import BEST_NAME, CHECKPOINT_NAME

FORMAT = "savibench-train-checkpoint"
FORMAT_VERSION = 1


def save_checkpoint(path: Path, payload: dict) -> None:
    """Write ``payload`` atomically to ``path``."""
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    atomic_write_bytes(Path(path), buffer.getvalue())


_EXPORTED_KEYS = ("format", "format_version", "agent", "agent_version", "task", "preset", "config", "update",
                  "steps", "episodes", "wall_seconds", "world_size", "best_val_spl", "observation_keys", "label_keys",
                  "stages")


def stage_steps(payload: dict) -> list[int]:
    """Env steps of every stage a checkpoint's weights went through, the earlier stages first and its own last
    (one item for a one-stage run): what a budget counts."""
    return [int(stage["steps"]) for stage in payload.get("stages") or []] + [int(payload["steps"])]


def export_weights(checkpoint: str | Path, out: str | Path) -> dict:
    """Write ``checkpoint``'s policy in float16 with its header to ``out`` (atomically); the written payload."""
    payload = load_checkpoint(checkpoint)
    exported = {key: payload[key] for key in _EXPORTED_KEYS if key in payload}
    exported["policy"] = {name: value.half() if value.is_floating_point() else value
                          for name, value in payload["policy"].items()}
    exported["exported"] = True
    save_checkpoint(Path(out), exported)
    return exported


def read_checkpoint_file(path: str | Path, command: str = "savibench train") -> tuple[Path, object]:
    """The file (a run directory means its latest checkpoint) and what it holds, loaded with
    ``weights_only=True``; a one-line error naming ``command`` when it is missing or unreadable."""
    path = Path(path)
    if path.is_dir():
        path = path / CHECKPOINT_NAME
    if not path.is_file():
        raise SavibenchError(f"checkpoint {str(path)!r} does not exist; pass a file written by `{command}` "
                             f"(RUN_DIR/{CHECKPOINT_NAME} or RUN_DIR/{BEST_NAME}).")
    try:
        return path, torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises many types for a truncated or foreign file; all mean unreadable
        raise SavibenchError(f"checkpoint {str(path)!r} cannot be read ({type(exc).__name__}); it is truncated or "
                             "not a torch file: pass another checkpoint or train again.") from None


def load_checkpoint(path: str | Path, agent: str | None = None) -> dict:
    """A checkpoint file (or a run directory's latest), checked to be one, and of ``agent`` if given."""
    path, payload = read_checkpoint_file(path)
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise SavibenchError(f"checkpoint {str(path)!r} is not a savibench training checkpoint (no "
                             f"format {FORMAT!r}); pass a file written by `savibench train`.")
    if payload.get("format_version") != FORMAT_VERSION:
        raise SavibenchError(f"checkpoint {str(path)!r} has format_version {payload.get('format_version')!r}, "
                             f"expected {FORMAT_VERSION}; train it again with this savibench.")
    if agent is not None and payload.get("agent") != agent:
        raise SavibenchError(f"checkpoint {str(path)!r} was trained for agent {payload.get('agent')!r}, not "
                             f"{agent!r}; pass a checkpoint of {agent!r}.")
    return payload
