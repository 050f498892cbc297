"""Training stages: start a run from another run's weights (``--init-from``), re-initialise some of its
parts (``--reinit``) and freeze others (``--freeze``), as SAVi's and SMT's two-stage training does.

Parts are the named sub-networks a policy declares (:meth:`savibench.train.policy.ActorCritic.parts`).
``init_policy`` copies every parameter and buffer of the checkpoint whose name and shape match the new
policy, except those of re-initialised parts, which keep the fresh initialisation; a tensor whose shape
differs outside a re-initialised part is refused in one line (a checkpoint of another preset, say). The
new run's budget counts the earlier stages' env steps too (:func:`stage_record`), so a two-stage agent's
results say what it cost in all.

An agent that declares its second stage (``stage_two_freeze`` and ``stage_two_reinit``: SAVi, SMT+Audio) trains
both from one ``savibench train`` when no stage option is given (:func:`stage_runs`): stage 1 with a memory of 1
on :data:`STAGE_ONE_SHARE` of the budget in ``OUT/stage-1``, then stage 2 in ``OUT`` from stage 1's best
checkpoint (its latest if it never validated), freezing and re-initialising the declared parts.

A variant of such an agent (SAVi's ablations) can take its stage 1 from another run of the agent instead of
training one (``--stage-one-from RUN``: that run's finished ``RUN/stage-1``, of the same task and preset, without an
ablation or with the same one), and train only stage 2, on the rest of the budget. The budget still counts both
stages. Parts an ablation builds its own way (SAVi's offline location predictor) are re-initialised rather than
loaded (the agent's ``shared_stage_one_reinit``).
"""

from __future__ import annotations

import dataclasses
import hashlib
from pathlib import Path

from torch import nn

from savibench.errors import SavibenchError
from savibench.train import BEST_NAME, CHECKPOINT_NAME, RUN_FILE
from savibench.train.checkpoint import load_checkpoint
from savibench.train.run_dir import RunDirectory
from savibench.train.scene_memory import STAGE_MEMORY

STAGE_ONE_SHARE = 0.5  # of the env-step budget, for stage 1 of a two-stage agent (the rest is stage 2's)
STAGE_ONE_DIR = "stage-1"  # stage 1's run directory inside OUT


def stage_folders(run: Path) -> list[RunDirectory]:
    """The run directories of a run's own stages that hold a ``run.json``, in order: ``RUN/stage-1`` (a two-stage
    run's), then ``RUN``."""
    return [RunDirectory(folder) for folder in (Path(run) / STAGE_ONE_DIR, Path(run)) if folder.joinpath(
        RUN_FILE).is_file()]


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
    _check_memory_grows(policy, payload, checkpoint, reinit)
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


def _check_memory_grows(policy: nn.Module, payload: dict, checkpoint: str, reinit: tuple[str, ...]) -> None:
    """A later stage of a memory policy (one that re-initialises parts) starts from a shorter memory's checkpoint:
    stage 2 (150 steps) from stage 1 (1 step), never from a stage-2 checkpoint."""
    memory_size = getattr(policy, "memory_size", None)
    if not reinit or memory_size is None:
        return
    saved = (payload.get("config") or {}).get("memory_size") or STAGE_MEMORY[2]  # None: the agents' default
    if saved >= memory_size:
        raise SavibenchError(f"--init-from {str(checkpoint)!r} remembers {saved} steps and this stage {memory_size}; "
                             f"a later stage starts from an earlier one's checkpoint (stage 1: --memory-size "
                             f"{STAGE_MEMORY[1]}).")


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
                       "wall_seconds": round(float(payload.get("wall_seconds", 0.0)), 1),
                       "checkpoint_sha256": digest, "next_freeze": list(freeze), "next_reinit": list(reinit)}]


def two_stage(config, agent_class: type) -> bool:
    """Whether ``savibench train`` runs both stages of ``agent_class``: it declares a second stage, its policy has
    a memory (not the GRU ablation) and no stage option (memory size, init-from, freeze, reinit) was given."""
    declared = hasattr(agent_class, "stage_two_freeze") and hasattr(agent_class, "stage_two_reinit")
    by_hand = config.memory_size is not None or config.init_from or config.freeze or config.reinit
    return declared and not by_hand and config.ablation != "gru"


def stage_runs(config, out: Path, agent_class: type, stage_one_from: Path | None = None) -> list[tuple[object, Path]]:
    """The (configuration, run directory) of each run ``savibench train`` makes for ``config``: one, or the two
    stages (module docstring); stage 2's ``init_from`` is stage 1's directory, resolved by :func:`stage_one_result`
    once stage 1 has run. With ``stage_one_from``, only stage 2, from that run's finished stage 1. ``config`` is a
    :class:`~savibench.train.trainer.TrainConfig`."""
    if not two_stage(config, agent_class):
        if stage_one_from is not None and config.ablation == "gru":
            raise SavibenchError("--stage-one-from does not apply to the 'gru' ablation, which trains in one stage "
                                 "(no memory); leave it out.")
        if stage_one_from is not None:
            raise SavibenchError(f"--stage-one-from is for an agent trained in two stages by one command "
                                 f"({config.agent!r} with these options is not): leave out --memory-size, "
                                 "--init-from, --freeze and --reinit.")
        return [(config, Path(out))]
    total = config.resolved().steps
    first = max(1, round(total * STAGE_ONE_SHARE))
    if total - first < 1:
        raise SavibenchError(f"--steps {total} is too few for two stages; give at least 2.")
    stage_one = dataclasses.replace(config, steps=first, memory_size=STAGE_MEMORY[1])
    stage_two = dataclasses.replace(config, steps=total - first, init_from=str(Path(out) / STAGE_ONE_DIR),
                                    freeze=tuple(agent_class.stage_two_freeze),
                                    reinit=tuple(agent_class.stage_two_reinit))
    if stage_one_from is not None:
        shared = shared_stage_one(Path(stage_one_from), config, first)
        own = tuple((getattr(agent_class, "shared_stage_one_reinit", None) or {}).get(config.ablation, ()))
        return [(dataclasses.replace(stage_two, init_from=stage_one_result(shared),
                                     reinit=(*stage_two.reinit, *own)), Path(out))]
    return [(stage_one, Path(out) / STAGE_ONE_DIR), (stage_two, Path(out))]


def shared_stage_one(run: Path, config, steps: int) -> Path:
    """``run``'s stage-1 directory, checked to be a finished stage 1 (``steps`` env steps) that ``config``'s
    stage 2 may start from: the same agent, task and preset, and no ablation or ``config``'s."""
    from savibench.train.run_dir import RunDirectory

    folder = RunDirectory(run / STAGE_ONE_DIR)
    header = folder.header()
    if header is None:
        raise SavibenchError(f"--stage-one-from {str(run)!r} holds no stage 1 ({folder.path}/run.json); train the "
                             f"full model there first: savibench train --agent {config.agent} --out {run}.")
    theirs = (header.get("agent"), header.get("task"), header.get("preset"))
    if theirs != (config.agent, config.task, config.preset):
        raise SavibenchError(f"--stage-one-from {str(run)!r} is a run of {theirs[0]!r} on {theirs[1]!r} (preset "
                             f"{theirs[2]!r}), not {config.agent!r} on {config.task!r} ({config.preset!r}).")
    ablation = (header.get("config") or {}).get("ablation")
    if ablation not in (None, config.ablation):
        raise SavibenchError(f"--stage-one-from {str(run)!r} trained the ablation {ablation!r}; share the full "
                             "model's stage 1 (a run without --ablation) or the same ablation's.")
    done = folder.trained_steps()
    if done < steps:
        raise SavibenchError(f"--stage-one-from {str(run)!r}: its stage 1 has {done:,} of {steps:,} env steps; "
                             f"finish it first (savibench train --agent {config.agent} --out {run} --resume).")
    return folder.path


def stage_one_result(run_dir: Path) -> str:
    """The checkpoint stage 2 starts from: ``run_dir``'s best, else its latest."""
    best = Path(run_dir) / BEST_NAME
    return str(best if best.exists() else Path(run_dir) / CHECKPOINT_NAME)
