"""Navigation metrics per episode and their scene-clustered bootstrap intervals.

Per episode (as the SAVi paper and SoundSpaces define them): success, SPL, SNA, distance to goal (DTG),
normalised DTG, success when silent (SWS) and the episode's silence ratio. Across episodes: means with
95% bootstrap intervals clustered by scene, and paired differences between two agents on the same
episodes. Everything here is a pure function of numbers the simulator hands over; nothing touches the
simulator.

Example::

    outcome = EpisodeOutcome(episode_id="e1", scene_id="s1", success=True, geodesic_start=6.0,
                             path_length=8.0, final_distance=0.0, num_actions=12, optimal_actions=10,
                             steps=12, sound_duration=5.0, ended_silent=True)
    episode_metrics(outcome)["spl"]  # 0.75
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from savibench.errors import SavibenchError

METRICS = ("success", "spl", "sna", "dtg", "sws")
"""The five headline metrics of the paper's tables, in table order."""

EPISODE_METRICS = ("success", "spl", "sna", "dtg", "normalized_dtg", "sws", "silence_ratio")
"""Every key :func:`episode_metrics` returns, in a stable order."""

SECONDS_PER_STEP = 1.0
"""Audio time covered by one simulator step."""

# Upper bound on episode draws held in memory at once while bootstrapping (a few tens of MB).
_MAX_DRAWS_PER_BATCH = 1 << 22


@dataclass(frozen=True)
class EpisodeOutcome:
    """What the simulator reports about one finished episode; the input to :func:`episode_metrics`."""

    episode_id: str
    scene_id: str
    success: bool
    """STOP was issued on a view point of the goal instance (another instance of the category fails)."""
    geodesic_start: float
    """d0: geodesic distance from the start to the nearest goal view point, metres."""
    path_length: float
    """Distance the agent actually walked, metres."""
    final_distance: float
    """Geodesic distance to the nearest goal view point when the episode ended, metres."""
    num_actions: int
    """Every action the agent took, turns, blocked moves and STOP included."""
    optimal_actions: int
    """n*: fewest actions (moves, turns and the final STOP) that reach a view point from the start pose."""
    steps: int
    """Step count when the episode ended."""
    sound_duration: float
    """How long the goal sound plays, seconds."""
    ended_silent: bool
    """The step count exceeded the sound's duration when the episode ended."""

    def __post_init__(self) -> None:
        if not self.geodesic_start > 0:
            raise self._invalid("geodesic_start", self.geodesic_start, "must be > 0 m")
        for name in ("path_length", "final_distance"):
            if not getattr(self, name) >= 0:
                raise self._invalid(name, getattr(self, name), "must be >= 0 m")
        for name in ("num_actions", "steps"):
            if getattr(self, name) < 0:
                raise self._invalid(name, getattr(self, name), "must be >= 0")
        if self.optimal_actions < 1:
            raise self._invalid("optimal_actions", self.optimal_actions, "must be >= 1 (STOP counts)")
        if not self.sound_duration > 0:
            raise self._invalid("sound_duration", self.sound_duration, "must be > 0 s")
        silent = self.steps * SECONDS_PER_STEP > self.sound_duration
        if self.ended_silent != silent:
            raise self._invalid(
                "ended_silent", self.ended_silent,
                f"contradicts steps={self.steps} and sound_duration={self.sound_duration} s "
                f"(silent means steps exceed the duration)",
            )

    def _invalid(self, field: str, value: object, problem: str) -> SavibenchError:
        return SavibenchError(
            f"episode {self.episode_id!r}: {field}={value!r} {problem}; fix the episode record or simulator."
        )


def episode_metrics(outcome: EpisodeOutcome) -> dict[str, float]:
    """Return every metric of one episode, keyed as :data:`EPISODE_METRICS`.

    success and sws are 0/1; spl and sna lie in [0, 1]; dtg is in metres and defined for failures
    too; normalized_dtg = dtg / d0; silence_ratio = n* / sound duration in steps (> 1 means no agent
    can arrive while the goal still sounds).
    """
    success = 1.0 if outcome.success else 0.0
    d0 = outcome.geodesic_start
    n_star = outcome.optimal_actions
    return {
        "success": success,
        "spl": success * d0 / max(d0, outcome.path_length),
        "sna": success * n_star / max(n_star, outcome.num_actions),
        "dtg": outcome.final_distance,
        "normalized_dtg": outcome.final_distance / d0,
        "sws": success * (1.0 if outcome.ended_silent else 0.0),
        "silence_ratio": n_star / (outcome.sound_duration / SECONDS_PER_STEP),
    }


def bootstrap_ci(
    values: Sequence[float] | np.ndarray,
    scene_ids: Sequence[str],
    n_resamples: int = 2000,
    confidence: float = 0.95,
    seed: int = 0,
) -> tuple[float, float, float]:
    """Return (mean, low, high): the episode mean with a scene-clustered percentile bootstrap interval.

    Each resample draws the scenes with replacement, then, inside every drawn scene, that scene's
    episodes with replacement (two-stage cluster bootstrap); its statistic is the mean over all drawn
    episodes, matching the reported episode mean. With a single scene only the second stage varies,
    so the interval is the ordinary episode-level one; constant values give a zero-width interval.

    The resampling is numpy ``Generator`` index arithmetic rather than ``scipy.stats.bootstrap``:
    scipy resamples observations independently (or paired), and nesting a second, within-scene draw
    would need a statistic with its own hidden random state, which scipy's vectorised batches and
    BCa jackknife do not expect. The same seed and inputs always give the same interval.
    """
    sample = np.asarray(values, dtype=float)
    _check_bootstrap_inputs(sample, scene_ids, n_resamples, confidence)
    scenes, scene_of_episode = np.unique(np.asarray(scene_ids, dtype=str), return_inverse=True)
    order = np.argsort(scene_of_episode, kind="stable")
    scene_size = np.bincount(scene_of_episode, minlength=len(scenes))
    scene_start = np.concatenate(([0], np.cumsum(scene_size)[:-1]))
    means = _resampled_means(sample[order], scene_start, scene_size, n_resamples, np.random.default_rng(seed))
    tail = (1.0 - confidence) / 2.0
    low, high = np.quantile(means, [tail, 1.0 - tail])
    # Every resample mean lies in [min, max]; clipping only removes rounding so constant data collapse.
    lowest, highest = sample.min(), sample.max()
    mean, low, high = np.clip([sample.mean(), low, high], lowest, highest)
    return float(mean), float(low), float(high)


def _check_bootstrap_inputs(
    sample: np.ndarray, scene_ids: Sequence[str], n_resamples: int, confidence: float
) -> None:
    if sample.ndim != 1 or sample.size == 0:
        raise SavibenchError("bootstrap values are empty; evaluate at least one episode first.")
    if len(scene_ids) != sample.size:
        raise SavibenchError(
            f"bootstrap got {sample.size} values but {len(scene_ids)} scene ids; pass one scene id per value."
        )
    if not np.all(np.isfinite(sample)):
        raise SavibenchError("bootstrap values contain NaN or infinity; check the per-episode metrics.")
    if n_resamples < 1:
        raise SavibenchError(f"n_resamples={n_resamples} must be >= 1; the default is 2000.")
    if not 0.0 < confidence < 1.0:
        raise SavibenchError(f"confidence={confidence} must lie strictly between 0 and 1, e.g. 0.95.")


def _resampled_means(
    grouped: np.ndarray,
    scene_start: np.ndarray,
    scene_size: np.ndarray,
    n_resamples: int,
    rng: np.random.Generator,
) -> np.ndarray:
    """Two-stage resample means; ``grouped`` holds the values sorted so each scene is contiguous."""
    n_scenes = len(scene_size)
    batch = max(1, _MAX_DRAWS_PER_BATCH // (n_scenes * int(scene_size.max())))
    means = np.empty(n_resamples)
    for first in range(0, n_resamples, batch):
        count = min(batch, n_resamples - first)
        chosen = rng.integers(0, n_scenes, size=count * n_scenes)
        drawn_sizes = scene_size[chosen]
        within = rng.integers(0, np.repeat(drawn_sizes, drawn_sizes))
        picked = grouped[np.repeat(scene_start[chosen], drawn_sizes) + within]
        episodes_per_resample = drawn_sizes.reshape(count, n_scenes).sum(axis=1)
        resample_of_draw = np.repeat(np.arange(count), episodes_per_resample)
        sums = np.bincount(resample_of_draw, weights=picked, minlength=count)
        means[first : first + count] = sums / episodes_per_resample
    return means


def aggregate(
    records: Sequence[Mapping[str, object]],
    seed: int = 0,
    metrics: Sequence[str] | None = None,
    n_resamples: int = 2000,
    confidence: float = 0.95,
) -> dict[str, dict[str, float]]:
    """Return ``{metric: {"mean", "ci_low", "ci_high"}}`` over per-episode records.

    Each record carries ``scene_id`` and the metric values of one episode. ``metrics`` defaults to the
    :data:`EPISODE_METRICS` keys found in the first record. Every metric uses the same seed, so all
    intervals come from the same scene and episode resamples.
    """
    if not records:
        raise SavibenchError("no episode records to aggregate; evaluate at least one episode first.")
    names = list(metrics) if metrics is not None else [m for m in EPISODE_METRICS if m in records[0]]
    if not names:
        raise SavibenchError(
            f"the first episode record has none of the metrics {', '.join(EPISODE_METRICS)}; "
            "pass records built from episode_metrics()."
        )
    scene_ids = [str(_field(record, "scene_id", index)) for index, record in enumerate(records)]
    summary = {}
    for name in names:
        values = [float(_field(record, name, index)) for index, record in enumerate(records)]
        mean, low, high = bootstrap_ci(values, scene_ids, n_resamples, confidence, seed)
        summary[name] = {"mean": mean, "ci_low": low, "ci_high": high}
    return summary


def _field(record: Mapping[str, object], key: str, index: int) -> object:
    if key not in record:
        episode = record.get("episode_id", f"#{index}")
        raise SavibenchError(
            f"episode record {episode} has no {key!r}; every record needs scene_id and the metrics."
        )
    return record[key]


@dataclass(frozen=True)
class PairedDifference:
    """Mean per-episode difference a − b between two agents, with its scene-clustered interval."""

    mean: float
    ci_low: float
    ci_high: float
    n_episodes: int
    """Episodes both agents ran, the only ones compared."""
    n_scenes: int
    excludes_zero: bool
    """The interval lies strictly on one side of 0: the agents differ at the chosen confidence."""


def paired_difference(
    a: Mapping[str, float],
    b: Mapping[str, float],
    scene_of: Mapping[str, str],
    seed: int = 0,
    n_resamples: int = 2000,
    confidence: float = 0.95,
) -> PairedDifference:
    """Compare two agents on the episodes both ran: mean of a − b with a scene-clustered interval.

    ``a`` and ``b`` map episode id to one metric's value; ``scene_of`` maps episode id to scene id.
    Episodes only one agent ran are ignored. Pairing removes the episode-difficulty variance that
    makes overlapping per-agent intervals a poor test.
    """
    shared = sorted(set(a) & set(b))
    if not shared:
        raise SavibenchError(
            f"the two agents share no episode ids ({len(a)} vs {len(b)} episodes); "
            "compare results evaluated on the same episode dataset."
        )
    missing = [episode for episode in shared if episode not in scene_of]
    if missing:
        raise SavibenchError(
            f"episode {missing[0]!r} has no scene in scene_of ({len(missing)} missing); "
            "pass the scene of every shared episode."
        )
    differences = [float(a[episode]) - float(b[episode]) for episode in shared]
    scene_ids = [scene_of[episode] for episode in shared]
    mean, low, high = bootstrap_ci(differences, scene_ids, n_resamples, confidence, seed)
    return PairedDifference(
        mean=mean,
        ci_low=low,
        ci_high=high,
        n_episodes=len(shared),
        n_scenes=len(set(scene_ids)),
        excludes_zero=low > 0.0 or high < 0.0,
    )
