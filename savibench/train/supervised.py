"""Supervised training of a module on an offline dataset, with a val split and the best checkpoint kept.

A :class:`SupervisedObjective` names what is trained and how: ``build(preset)`` makes the module (network
widths of a training preset), ``loss(module, batch)`` returns named scalar tensors with ``"loss"`` the
total that is minimised (the others are reported), ``baseline(train, val)`` what a label-blind predictor
scores, and ``dataset`` names the data it reads. The library's objectives train the goal descriptor
(:mod:`savibench.train.descriptor`) on :mod:`savibench.data.audio_pairs`: :data:`OBJECTIVES`.

:func:`train_supervised` runs Adam over shuffled minibatches drawn from a seeded generator and, after
every epoch, scores the val split and writes one line to ``metrics.jsonl``, ``checkpoint.pt`` (to
resume) and, when the val loss is the lowest so far, ``best.pt``. Checkpoints hold tensors, numbers,
strings, lists and dicts only, so they load with ``torch.load(weights_only=True)``::

    format, format_version     "savibench-supervised-checkpoint", 1
    objective, preset          the objective's name, the training preset of its module
    config                     epochs, batch_size, lr, seed and the datasets' specs
    epoch                      epochs finished
    module, optimizer          state dicts
    generator                  the minibatch generator's state after that epoch
    best_val_loss, best_epoch  the lowest val loss so far and its epoch

A resumed run continues from ``checkpoint.pt`` and ends with the same weights as an uninterrupted one.
"""

from __future__ import annotations

import functools
import json
import math
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn

from savibench.data.audio_pairs import AudioPairs
from savibench.errors import SavibenchError, unknown
from savibench.sim.acoustics import simulator_versions
from savibench.sim.cache import atomic_write_bytes
from savibench.sim.semantics import CATEGORIES
from savibench.train import BEST_NAME, CHECKPOINT_NAME, METRICS_FILE, RUN_FILE
from savibench.train.checkpoint import read_checkpoint_file, save_checkpoint
from savibench.train.descriptor import CategoryPredictor, LocationPredictor

FORMAT = "savibench-supervised-checkpoint"
FORMAT_VERSION = 1
EVAL_BATCH = 1024

Batch = dict[str, torch.Tensor]


class SupervisedObjective(ABC):
    """What a supervised run trains: the module, its loss on a batch, and the dataset it reads."""

    name: str = ""
    dataset: str = "audio-pairs"  # the offline dataset it reads (`savibench data audio`)

    @property
    def distractor_data(self) -> bool:
        """Whether it reads pairs that also hear a distractor (`savibench data audio --distractor`)."""
        return False

    @abstractmethod
    def build(self, preset: str) -> nn.Module:
        """A freshly initialised module with training preset ``preset``'s widths."""

    @abstractmethod
    def loss(self, module: nn.Module, batch: Batch) -> dict[str, torch.Tensor]:
        """Named scalar tensors on ``batch``; ``"loss"`` is the total that is minimised."""

    @abstractmethod
    def baseline(self, train: AudioPairs, val: AudioPairs) -> dict[str, float]:
        """What a predictor that ignores the input scores on ``val``, knowing ``train``'s labels."""


@dataclass(frozen=True)
class LocationObjective(SupervisedObjective):
    """f_D^L: MSE of the predicted goal offset (forward, rightward) in metres; reports the mean error in m."""

    category_input: bool = False  # the distractor task's variant: the one-hot target category is an input

    @property
    def name(self) -> str:
        return "location-with-category" if self.category_input else "location"

    @property
    def distractor_data(self) -> bool:
        """The category-reading variant is the distractor task's: its pairs hear a distractor too."""
        return self.category_input

    def build(self, preset: str) -> nn.Module:
        return LocationPredictor(preset, category_input=self.category_input)

    def loss(self, module: nn.Module, batch: Batch) -> dict[str, torch.Tensor]:
        onehot = nn.functional.one_hot(batch["category"], len(CATEGORIES)) if self.category_input else None
        offset = module(batch["spectrogram"], onehot) if self.category_input else module(batch["spectrogram"])
        return _offset_scores(offset, batch["goal_offset"])

    def baseline(self, train: AudioPairs, val: AudioPairs) -> dict[str, float]:
        mean = train.goal_offset.mean(dim=0).expand_as(val.goal_offset)
        return {f"mean_{key}": float(value) for key, value in _offset_scores(mean, val.goal_offset).items()}


def _offset_scores(predicted: torch.Tensor, target: torch.Tensor) -> dict[str, torch.Tensor]:
    squared = (predicted - target).square()
    return {"loss": squared.sum(dim=1).mean(), "error_m": squared.sum(dim=1).sqrt().mean()}


@dataclass(frozen=True)
class CategoryObjective(SupervisedObjective):
    """f_D^C: cross-entropy over the 21 categories; reports the accuracy."""

    name: str = "category"

    def build(self, preset: str) -> nn.Module:
        return CategoryPredictor(preset)

    def loss(self, module: nn.Module, batch: Batch) -> dict[str, torch.Tensor]:
        logits = module(batch["spectrogram"])
        return {"loss": nn.functional.cross_entropy(logits, batch["category"]),
                "accuracy": (logits.argmax(dim=1) == batch["category"]).float().mean()}

    def baseline(self, train: AudioPairs, val: AudioPairs) -> dict[str, float]:
        majority = int(torch.bincount(train.category, minlength=len(CATEGORIES)).argmax())
        return {"majority_accuracy": float((val.category == majority).float().mean()),
                "chance_accuracy": 1.0 / len(CATEGORIES)}


OBJECTIVES: dict[str, SupervisedObjective] = {
    objective.name: objective
    for objective in (LocationObjective(), LocationObjective(category_input=True), CategoryObjective())
}


def objective_named(name: str) -> SupervisedObjective:
    """The library's objective called ``name`` (see :data:`OBJECTIVES`)."""
    if name not in OBJECTIVES:
        raise unknown("supervised module", name, OBJECTIVES)
    return OBJECTIVES[name]


@dataclass(frozen=True)
class SupervisedConfig:
    """The settings of a supervised run."""

    epochs: int = 5  # passes over the train split
    batch_size: int = 256  # pairs per Adam step
    lr: float = 1e-3  # Adam learning rate (SS: 1e-3 for the descriptor)
    seed: int = 0  # seeds the module's initialisation and the minibatch order
    preset: str = "cpu"  # training preset: the module's widths

    def check(self) -> None:
        """A one-line error for a setting that cannot run."""
        for name in ("epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise SavibenchError(f"{name} {getattr(self, name)} must be at least 1.")
        if not self.lr > 0:
            raise SavibenchError(f"learning rate {self.lr} must be positive, e.g. 1e-3.")


def evaluate_supervised(objective: SupervisedObjective, module: nn.Module, data: AudioPairs) -> dict[str, float]:
    """The objective's scores averaged over every pair of ``data`` (in chunks, without gradients)."""
    module.eval()
    totals: dict[str, float] = {}
    with torch.no_grad():
        for indices in torch.arange(len(data)).split(EVAL_BATCH):
            for key, value in objective.loss(module, data.batch(indices)).items():
                totals[key] = totals.get(key, 0.0) + float(value) * len(indices)
    return {key: value / len(data) for key, value in totals.items()}


def _payload(objective: SupervisedObjective, config: SupervisedConfig, specs: dict, epoch: int, module: nn.Module,
             optimizer: torch.optim.Optimizer, generator: torch.Generator, best: tuple[float, int]) -> dict:
    return {"format": FORMAT, "format_version": FORMAT_VERSION, "objective": objective.name,
            "preset": config.preset, "config": {**asdict(config), **specs}, "epoch": epoch,
            "module": module.state_dict(), "optimizer": optimizer.state_dict(), "generator": generator.get_state(),
            "best_val_loss": best[0], "best_epoch": best[1]}


def load_supervised_checkpoint(path: str | Path, objective: str | None = None) -> dict:
    """A checkpoint written by :func:`train_supervised` (or a run directory's latest), checked to be one."""
    path, payload = read_checkpoint_file(path, "savibench data train")
    if not isinstance(payload, dict) or payload.get("format") != FORMAT \
            or payload.get("format_version") != FORMAT_VERSION:
        raise SavibenchError(f"checkpoint {str(path)!r} is not a supervised checkpoint of format {FORMAT!r} version "
                             f"{FORMAT_VERSION}; pass a file written by `savibench data train`.")
    if objective is not None and payload["objective"] != objective:
        raise SavibenchError(f"checkpoint {str(path)!r} trains module {payload['objective']!r}, not {objective!r}; "
                             "pass another --out or the same --module.")
    return payload


def export_module_weights(checkpoint: str | Path, out: str | Path) -> dict:
    """Write ``checkpoint``'s module in float16 with its header (objective, preset, config, epoch, best val loss)
    to ``out``, atomically, without optimiser or generator state (``"exported": True``): it loads with
    :func:`load_trained_module` but cannot resume. The written payload."""
    payload = load_supervised_checkpoint(checkpoint)
    exported = {key: payload[key] for key in ("format", "format_version", "objective", "preset", "config", "epoch",
                                              "best_val_loss", "best_epoch")}
    exported["module"] = {name: value.half() if value.is_floating_point() else value
                          for name, value in payload["module"].items()}
    exported["exported"] = True
    save_checkpoint(Path(out), exported)
    return exported


def load_trained_module(path: str | Path) -> nn.Module:
    """The trained module of a supervised checkpoint (e.g. RUN_DIR/best.pt), in eval mode."""
    payload = load_supervised_checkpoint(path)
    module = objective_named(payload["objective"]).build(payload["preset"])
    module.load_state_dict(payload["module"])
    return module.eval()


def train_supervised(objective: SupervisedObjective, train_data: AudioPairs, val_data: AudioPairs, out_dir: Path,
                     config: SupervisedConfig, resume: bool = False,
                     on_batch: Callable[[int, int, int], None] | None = None,
                     on_epoch: Callable[[dict], None] | None = None) -> list[dict]:
    """Train ``objective``'s module on ``train_data``, scoring ``val_data`` after every epoch; the epochs'
    records (those of this call). ``on_batch(epoch, done, total)`` after every step, ``on_epoch(record)``
    after every epoch; ``resume`` continues ``out_dir``'s run up to ``config.epochs``."""
    config.check()
    out_dir = Path(out_dir)
    specs = {"train": asdict(train_data.spec), "val": asdict(val_data.spec)}
    torch.manual_seed(config.seed)
    module = objective.build(config.preset)
    optimizer = torch.optim.Adam(module.parameters(), lr=config.lr)
    generator = torch.Generator().manual_seed(config.seed)
    epoch, best = 0, (math.inf, 0)
    if resume:
        payload = load_supervised_checkpoint(out_dir, objective.name)
        if payload["preset"] != config.preset:
            raise SavibenchError(f"run {out_dir} trains preset {payload['preset']!r}, not {config.preset!r}; resume "
                                 "with the same --preset.")
        module.load_state_dict(payload["module"])
        optimizer.load_state_dict(payload["optimizer"])
        generator.set_state(payload["generator"])
        epoch, best = payload["epoch"], (payload["best_val_loss"], payload["best_epoch"])
        _keep_records(out_dir, epoch)
    else:
        if (out_dir / CHECKPOINT_NAME).exists():
            raise SavibenchError(f"{out_dir} already holds a run; pass --resume to continue it or another --out.")
        run = {"objective": objective.name, "config": {**asdict(config), **specs},
               "baseline": objective.baseline(train_data, val_data), "simulator": simulator_versions()}
        atomic_write_bytes(out_dir / RUN_FILE, json.dumps(run, indent=1).encode())
        atomic_write_bytes(out_dir / METRICS_FILE, b"")
    records = []
    while epoch < config.epochs:
        started = time.perf_counter()
        report = functools.partial(on_batch, epoch + 1) if on_batch else None
        train_scores = _train_epoch(objective, module, optimizer, train_data, config.batch_size, generator, report)
        epoch += 1
        val_scores = evaluate_supervised(objective, module, val_data)
        if val_scores["loss"] < best[0]:
            best = (val_scores["loss"], epoch)
        record = {"epoch": epoch, **{f"train_{k}": v for k, v in train_scores.items()},
                  **{f"val_{k}": v for k, v in val_scores.items()}, "best_epoch": best[1],
                  "seconds": time.perf_counter() - started}
        with open(out_dir / METRICS_FILE, "a") as metrics:  # first: a resume drops lines past its checkpoint
            metrics.write(json.dumps(record) + "\n")
        payload = _payload(objective, config, specs, epoch, module, optimizer, generator, best)
        if best[1] == epoch:
            save_checkpoint(out_dir / BEST_NAME, payload)
        save_checkpoint(out_dir / CHECKPOINT_NAME, payload)
        records.append(record)
        if on_epoch:
            on_epoch(record)
    return records


def _train_epoch(objective: SupervisedObjective, module: nn.Module, optimizer: torch.optim.Optimizer,
                 data: AudioPairs, batch_size: int, generator: torch.Generator,
                 on_batch: Callable[[int, int], None] | None) -> dict[str, float]:
    """One pass over ``data`` in shuffled minibatches; the scores averaged over its pairs."""
    module.train()
    totals: dict[str, float] = {}
    batches = torch.randperm(len(data), generator=generator).split(batch_size)
    for done, indices in enumerate(batches, start=1):
        scores = objective.loss(module, data.batch(indices))
        optimizer.zero_grad()
        scores["loss"].backward()
        optimizer.step()
        for key, value in scores.items():
            totals[key] = totals.get(key, 0.0) + float(value.detach()) * len(indices)
        if on_batch:
            on_batch(done, len(batches))
    return {key: value / len(data) for key, value in totals.items()}


def _keep_records(out_dir: Path, epochs: int) -> None:
    """Drop the metrics lines of epochs after the checkpoint's (written just before a kill)."""
    path = out_dir / METRICS_FILE
    lines = path.read_text().splitlines() if path.exists() else []
    kept = [line for line in lines if json.loads(line)["epoch"] <= epochs]
    atomic_write_bytes(path, "".join(line + "\n" for line in kept).encode())
