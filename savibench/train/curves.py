"""Learning curves of a training run (matplotlib, headless), from its ``metrics.jsonl``.

Six panels against env steps: success and SPL (training episodes, smoothed over updates, with the
validation points on top), episode reward, the PPO losses, the policy entropy, and throughput. A
stop warm-up (see :class:`~savibench.train.trainer.Trainer`) is shaded grey.
A training curve point is the mean over the episodes that ended in that update; updates in which
no episode ended leave a gap. :func:`plot_runs` overlays several runs (seeds, agents) on success,
SPL, reward, mean episode length and validation success.

A two-stage run (SAVi's, SMT+Audio's) is read as one curve over its whole budget (:func:`read_run_metrics`):
stage 1's records (``RUN/stage-1``) up to the checkpoint stage 2 started from, then the run's own, its steps
counted after the earlier stages'.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from savibench.errors import SavibenchError  # noqa: E402
from savibench.figures import save_figure  # noqa: E402
from savibench.train import METRICS_FILE  # noqa: E402


def read_metrics(run_dir: str | Path) -> tuple[list[dict], list[dict]]:
    """The train and val records of a run directory's ``metrics.jsonl``."""
    path = Path(run_dir) / METRICS_FILE
    if not path.is_file():
        raise SavibenchError(f"{str(run_dir)!r} has no {METRICS_FILE}; pass a run directory written by "
                             "`savibench train --out RUN_DIR`.")
    records = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if line.strip():
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError:
                raise SavibenchError(f"{path}: line {number} is not JSON; the file was edited or truncated.") from None
    train = [r for r in records if r.get("kind") == "train"]
    if not train:
        raise SavibenchError(f"{path} holds no training updates yet; plot it after the first update.")
    return train, [r for r in records if r.get("kind") == "val"]


def read_run_metrics(run_dir: str | Path) -> tuple[list[dict], list[dict], list[int]]:
    """The train and val records of a run across its training stages, and the env steps at which each later
    stage began: stage 1's records (``RUN/stage-1``, when the run trained its own) first, then the run's own,
    their steps counted after the earlier stages' (``run.json``'s ``stages``; a stage 1 shared from another run
    through ``--stage-one-from`` counts too, though its records are that run's). Stage 1's records end at the
    checkpoint stage 2 started from: the updates after it were not carried on. A single-stage run reads as
    :func:`read_metrics`, with no boundaries."""
    from savibench.train.run_dir import RunDirectory
    from savibench.train.stages import STAGE_ONE_DIR

    run = Path(run_dir)
    stage_one = run / STAGE_ONE_DIR
    train, val, boundaries = [], [], []
    if (stage_one / METRICS_FILE).is_file():
        train, val = read_metrics(stage_one)
    own = run / METRICS_FILE
    if train and not (own.is_file() and own.read_text().strip()):
        return train, val, boundaries  # stage 2 has not started, or has finished no update yet
    own_train, own_val = read_metrics(run)
    earlier = sum(int(stage["steps"]) for stage in (RunDirectory(run).header() or {}).get("stages") or [])
    if earlier:
        boundaries.append(earlier)
    # stage 2 starts from a checkpoint of stage 1 (its best, say): stage 1's updates after it were not carried on
    train, val = ([r for r in records if r["steps"] <= earlier] for records in (train, val))
    shift = [{**record, "steps": record["steps"] + earlier} for record in own_train + own_val]
    return train + shift[:len(own_train)], val + shift[len(own_train):], boundaries


def _series(records: list[dict], key: str) -> tuple[np.ndarray, np.ndarray]:
    steps = np.array([r["steps"] for r in records], dtype=float)
    values = np.array([np.nan if r.get(key) is None else r[key] for r in records], dtype=float)
    return steps, values


def smoothed(values: np.ndarray, window: int) -> np.ndarray:
    """Trailing mean over ``window`` points, ignoring NaN (NaN where the whole window is NaN)."""
    present = ~np.isnan(values)
    sums = np.cumsum(np.where(present, values, 0.0))
    counts = np.cumsum(present)
    sums[window:] = sums[window:] - sums[:-window]
    counts[window:] = counts[window:] - counts[:-window]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def plot_training(run_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the run's learning curves (PNG, default ``RUN_DIR/training.png``); returns the path."""
    train, val, boundaries = read_run_metrics(run_dir)
    out = Path(out) if out is not None else Path(run_dir) / "training.png"
    window = max(1, len(train) // 20)
    fig, axes = plt.subplots(2, 3, figsize=(13, 7), dpi=120)
    panels = [("success", "Success (%)", 100), ("spl", "SPL (%)", 100), ("reward", "episode reward", 1)]
    for ax, (key, label, scale) in zip(axes[0], panels, strict=True):
        steps, values = _series(train, key)
        ax.plot(steps, values * scale, color="tab:blue", alpha=0.25, linewidth=0.8)
        ax.plot(steps, smoothed(values, window) * scale, color="tab:blue", label=f"train (mean of {window})")
        if val and key != "reward":
            val_steps, val_values = _series(val, f"val_{key}")
            ax.plot(val_steps, val_values * scale, "o-", color="tab:orange", label="val")
        ax.set_title(label)
        ax.legend(fontsize=8)
    for key, color in (("policy_loss", "tab:red"), ("value_loss", "tab:green")):
        steps, values = _series(train, key)
        axes[1, 0].plot(steps, values, color=color, label=key.replace("_", " "))
    axes[1, 0].set_title("PPO losses")
    axes[1, 0].legend(fontsize=8)
    for ax, key, title in ((axes[1, 1], "entropy", "policy entropy (nats)"),
                           (axes[1, 2], "steps_per_second", "env steps / s")):
        steps, values = _series(train, key)
        ax.plot(steps, values, color="tab:purple")
        ax.set_title(title)
    warm = [r["steps"] for r in train if r.get("stop_warmup")]
    for ax in axes.flat:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
        for boundary in boundaries:
            ax.axvline(boundary, color="gray", linestyle=":", linewidth=1)
        if warm:  # training success there counts the trainer's STOPs on view points, not the policy's
            ax.axvspan(0, max(warm), color="0.85", zorder=0, label="_stop warm-up")
    fig.suptitle(f"training run {Path(run_dir).resolve().name}"
                 + (" (dotted: where stage 2 began)" if boundaries else "")
                 + (f" (grey: stop warm-up, the trainer STOPs on view points, to {max(warm) / 1e6:.2f}M steps)"
                    if warm else ""))
    return save_figure(fig, out)


def episode_curve(train: list[dict], key: str, boundaries: Sequence[int] = ()) -> tuple[np.ndarray, np.ndarray]:
    """(env steps, value) of a run's train records (:func:`read_run_metrics`): the mean of ``key`` over the
    training episodes that ended in a trailing window of a twentieth of the updates, or for ``key="length"``
    the env steps per episode over it (the window's steps over its episodes). NaN before the first whole
    window and where a window ended no episode. The first record's steps count from the end of a stage 1 whose
    records are another run's (a ``boundaries`` entry below it), else from 0."""
    window = max(1, len(train) // 20)
    steps = np.array([r["steps"] for r in train], dtype=float)
    ended = np.array([r.get("update_episodes") or 0 for r in train], dtype=float)
    if key == "length":
        start = max((b for b in (0, *boundaries) if train and b < train[0]["steps"]), default=0)
        total = np.diff([float(start), *steps])
    else:
        total = np.nan_to_num(_series(train, key)[1]) * ended
    with np.errstate(invalid="ignore", divide="ignore"):
        curve = np.where(smoothed(ended, window) > 0, smoothed(total, window) / smoothed(ended, window), np.nan)
    curve[: window - 1] = np.nan  # only whole windows: the first few episodes alone say little
    return steps, curve


def plot_runs(run_dirs: list[str | Path], out: str | Path, labels: list[str] | None = None,
              title: str | None = None, styles: list[dict] | None = None) -> Path:
    """Overlay several runs' smoothed success, SPL, episode reward and episode length on training episodes, and
    their validation success (PNG at ``out``); two-stage runs over both stages (:func:`read_run_metrics`).
    ``styles``: matplotlib line properties per run (colour, line style), else matplotlib's cycle."""
    runs = [read_run_metrics(run_dir) for run_dir in run_dirs]
    labels = labels or [Path(run_dir).resolve().name for run_dir in run_dirs]
    styles = styles or [{} for _ in run_dirs]
    fig, grid = plt.subplots(2, 3, figsize=(15, 8.6), dpi=120)
    axes, legend_cell = list(grid.flat[:5]), grid.flat[5]
    panels = (("success", "Success (%)", 100), ("spl", "SPL (%)", 100), ("reward", "episode reward", 1),
              ("length", "env steps per episode", 1))
    for (train, val, boundaries), label, style in zip(runs, labels, styles, strict=True):
        if val:
            val_steps, val_success = _series(val, "val_success")
            axes[4].plot(val_steps, val_success * 100, marker="o", markersize=2.5, linewidth=1, label=label,
                         **style)
        else:
            axes[4].plot([], [], label=label, **style)  # keeps the colours of the other panels
        for ax, (key, title_, scale) in zip(axes[:len(panels)], panels, strict=True):
            steps, curve = episode_curve(train, key, boundaries)
            ax.plot(steps, curve * scale, label=label, **style)
            ax.set_title(f"{title_}, training episodes")
    axes[4].set_title("Success (%), validation episodes")
    for ax in axes:
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    legend_cell.axis("off")
    legend_cell.legend(*axes[0].get_legend_handles_labels(), loc="center", fontsize=9, frameon=False)
    if title:
        fig.suptitle(title)
    return save_figure(fig, out)
