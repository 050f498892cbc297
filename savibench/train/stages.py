"""Training stages: start a run from another run's weights (``--init-from``), re-initialise some of its
parts (``--reinit``) and freeze others (``--freeze``), as SAVi's and SMT's two-stage training does.

Parts are the named sub-networks a policy declares (:meth:`savibench.train.policy.ActorCritic.parts`).
``init_policy`` copies every parameter and buffer of the checkpoint whose name and shape match the new
policy, except those of re-initialised parts, which keep the fresh initialisation; a tensor whose shape
differs outside a re-initialised part is refused in one line (a checkpoint of another preset, say). The
new run's budget counts the earlier stages' env steps too (:func:`stage_record`), so a two-stage agent's
results say what it cost in all.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from torch import nn

from savibench.errors import SavibenchError
from savibench.train import CHECKPOINT_NAME
from savibench.train.checkpoint import load_checkpoint


def check_parts(policy: nn.Module, names: tuple[str, ...], option: str) -> dict[str, nn.Module]:
    """The parts called ``names``; a one-line error lists the declared parts for an unknown one."""
    declared = policy.parts()
    unknown = [name for name in names if name not in declared]
    if unknown:
        raise SavibenchError(f"{option} {unknown[0]!r} is not a part of this agent's policy; its parts are: "
                             f"{', '.join(declared)}.")
    return {name: declared[name] for name in names}


def _part_prefixes(policy: nn.Module, parts: dict[str, nn.Module]) -> tuple[str, ...]:
    """The state-dict name prefixes of ``parts`` ('encoder.audio.' for the module at policy.encoder.audio)."""
    paths = {id(module): name for name, module in policy.named_modules()}
    return tuple(f"{paths[id(module)]}." for module in parts.values())


def init_policy(policy: nn.Module, checkpoint: str, agent: str, preset: str,
                reinit: tuple[str, ...] = ()) -> dict:
    """Load ``checkpoint``'s weights into ``policy`` but the ``reinit`` parts'; the checkpoint's header."""
    payload = load_checkpoint(checkpoint, agent=agent)
    if payload.get("preset") != preset:
        raise SavibenchError(f"--init-from {str(checkpoint)!r} was trained with preset {payload.get('preset')!r}, "
                             f"not {preset!r}; pass a checkpoint of the same preset.")
    skipped = _part_prefixes(policy, check_parts(policy, reinit, "--reinit"))
    own = policy.state_dict()
    loaded = {}
    for name, value in payload["policy"].items():
        if name not in own or name.startswith(skipped):
            continue
        if value.shape != own[name].shape:
            raise SavibenchError(f"--init-from {str(checkpoint)!r}: {name} has shape {tuple(value.shape)}, this "
                                 f"policy's is {tuple(own[name].shape)}; re-initialise its part with --reinit or "
                                 "pass a checkpoint of the same network.")
        loaded[name] = value.to(own[name].dtype)
    missing = [name for name in own if name not in loaded and not name.startswith(skipped)]
    if missing:
        raise SavibenchError(f"--init-from {str(checkpoint)!r} has no {missing[0]} (and {len(missing) - 1} more); "
                             "re-initialise those parts with --reinit or pass a checkpoint of this network.")
    policy.load_state_dict(loaded, strict=False)
    return payload


def freeze_parts(policy: nn.Module, freeze: tuple[str, ...]) -> int:
    """Stop the gradient of every parameter of the ``freeze`` parts; the number of frozen parameters."""
    frozen = 0
    for module in check_parts(policy, freeze, "--freeze").values():
        for parameter in module.parameters():
            parameter.requires_grad_(False)
            frozen += parameter.numel()
    return frozen


def stage_record(checkpoint: str, payload: dict, freeze: tuple[str, ...], reinit: tuple[str, ...]) -> list[dict]:
    """The stages behind a run started from ``checkpoint``: its own earlier stages, then itself."""
    path = Path(checkpoint)
    digest = hashlib.sha256((path / CHECKPOINT_NAME if path.is_dir() else path).read_bytes()).hexdigest()
    earlier = list(payload.get("stages") or [])
    return [*earlier, {"steps": int(payload["steps"]), "task": payload.get("task"),
                       "checkpoint_sha256": digest, "next_freeze": list(freeze), "next_reinit": list(reinit)}]
