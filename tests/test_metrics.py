"""Per-episode metrics against hand-computed values; bootstrap and paired-difference behaviour."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from savibench.errors import SavibenchError
from savibench.metrics import (
    EPISODE_METRICS,
    METRICS,
    EpisodeOutcome,
    aggregate,
    bootstrap_ci,
    episode_metrics,
    paired_difference,
)


def outcome(**changes: object) -> EpisodeOutcome:
    """A successful episode that ends while the sound still plays; override fields per test."""
    base = dict(
        episode_id="e0", scene_id="s0", success=True, geodesic_start=6.0, path_length=6.0,
        final_distance=0.0, num_actions=10, optimal_actions=10, steps=10, sound_duration=15.0,
        ended_silent=False,
    )
    base.update(changes)
    return EpisodeOutcome(**base)


def test_detour_of_known_length_gives_known_spl() -> None:
    metrics = episode_metrics(outcome(geodesic_start=6.0, path_length=8.0))
    assert metrics["spl"] == pytest.approx(0.75)
    assert metrics["success"] == 1.0


def test_path_shorter_than_geodesic_caps_spl_at_one() -> None:
    # Snapping to view points can make the walked path a little shorter than d0.
    assert episode_metrics(outcome(geodesic_start=6.0, path_length=5.5))["spl"] == 1.0


def test_stop_on_another_instance_fails_every_success_metric_but_keeps_dtg() -> None:
    metrics = episode_metrics(
        outcome(success=False, final_distance=4.5, steps=30, num_actions=30, ended_silent=True)
    )
    assert {key: metrics[key] for key in ("success", "spl", "sna", "sws")} == dict.fromkeys(
        ("success", "spl", "sna", "sws"), 0.0
    )
    assert metrics["dtg"] == 4.5
    assert metrics["normalized_dtg"] == pytest.approx(4.5 / 6.0)


def test_success_counts_for_sws_only_after_the_sound_stopped() -> None:
    after = episode_metrics(outcome(steps=16, num_actions=16, sound_duration=15.0, ended_silent=True))
    at_end = episode_metrics(outcome(steps=15, num_actions=15, sound_duration=15.0, ended_silent=False))
    assert after["sws"] == 1.0
    assert at_end["sws"] == 0.0


def test_sna_counts_turns_that_spl_ignores() -> None:
    # n* = 8 (6 moves, 1 turn, STOP); the agent turned 4 extra times in place: 12 actions, same path.
    metrics = episode_metrics(outcome(path_length=6.0, optimal_actions=8, num_actions=12, steps=12))
    assert metrics["spl"] == 1.0
    assert metrics["sna"] == pytest.approx(8 / 12)


def test_silence_ratio_is_optimal_actions_over_duration_in_steps() -> None:
    assert episode_metrics(outcome(optimal_actions=30, sound_duration=12.0))["silence_ratio"] == 2.5
    assert episode_metrics(outcome(optimal_actions=6, sound_duration=12.0))["silence_ratio"] == 0.5


def test_episode_metrics_returns_every_documented_key_and_headline_five_are_among_them() -> None:
    assert tuple(episode_metrics(outcome())) == EPISODE_METRICS
    assert METRICS == ("success", "spl", "sna", "dtg", "sws")
    assert set(METRICS) <= set(EPISODE_METRICS)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"geodesic_start": 0.0}, "geodesic_start"),
        ({"path_length": -1.0}, "path_length"),
        ({"optimal_actions": 0}, "optimal_actions"),
        ({"sound_duration": 0.0}, "sound_duration"),
        ({"steps": 20, "num_actions": 20, "ended_silent": False}, "ended_silent"),
    ],
)
def test_impossible_outcomes_are_rejected_naming_the_field(changes: dict, field: str) -> None:
    with pytest.raises(SavibenchError, match=field):
        outcome(**changes)


def test_outcome_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        outcome().success = False  # type: ignore[misc]


def scene_data(n_scenes: int, per_scene: int, scene_spread: float, seed: int) -> tuple[np.ndarray, list[str]]:
    """Values with scene effects of size ``scene_spread`` plus unit-scale episode noise."""
    rng = np.random.default_rng(seed)
    scene_effect = rng.normal(0.0, scene_spread, n_scenes)
    values = np.repeat(scene_effect, per_scene) + rng.normal(0.0, 1.0, n_scenes * per_scene)
    scene_ids = [f"scene{index}" for index in range(n_scenes) for _ in range(per_scene)]
    return values, scene_ids


def test_bootstrap_interval_contains_the_mean() -> None:
    values, scene_ids = scene_data(15, 20, 0.5, seed=1)
    mean, low, high = bootstrap_ci(values, scene_ids)
    assert mean == pytest.approx(values.mean())
    assert low < mean < high


def test_bootstrap_interval_narrows_with_more_data() -> None:
    small = bootstrap_ci(*scene_data(4, 10, 0.5, seed=2))
    large = bootstrap_ci(*scene_data(64, 40, 0.5, seed=2))
    # 16x the scenes should shrink the width by about 4x; demand at least 2x.
    assert large[2] - large[1] < 0.5 * (small[2] - small[1])


def test_bootstrap_is_deterministic_for_a_seed_and_varies_across_seeds() -> None:
    values, scene_ids = scene_data(10, 10, 0.5, seed=3)
    assert bootstrap_ci(values, scene_ids, seed=7) == bootstrap_ci(values, scene_ids, seed=7)
    assert bootstrap_ci(values, scene_ids, seed=7) != bootstrap_ci(values, scene_ids, seed=8)


def test_bootstrap_collapses_for_constant_values() -> None:
    assert bootstrap_ci([0.1] * 37, [f"s{index % 5}" for index in range(37)]) == (0.1, 0.1, 0.1)


def test_single_scene_still_reflects_episode_variation() -> None:
    mean, low, high = bootstrap_ci([0.0, 1.0] * 20, ["only"] * 40)
    assert mean == 0.5
    assert low < 0.5 < high


def test_clustered_interval_is_wider_than_episode_level_when_scenes_differ() -> None:
    # Five scenes whose means are far apart: the between-scene spread dominates the uncertainty.
    values, scene_ids = scene_data(5, 40, 5.0, seed=4)
    _, clustered_low, clustered_high = bootstrap_ci(values, scene_ids)
    _, naive_low, naive_high = bootstrap_ci(values, [str(index) for index in range(len(values))])
    assert clustered_high - clustered_low > 2.0 * (naive_high - naive_low)


def test_bootstrap_confidence_level_changes_the_width() -> None:
    values, scene_ids = scene_data(15, 10, 0.5, seed=5)
    _, low_90, high_90 = bootstrap_ci(values, scene_ids, confidence=0.90)
    _, low_99, high_99 = bootstrap_ci(values, scene_ids, confidence=0.99)
    assert high_99 - low_99 > high_90 - low_90


@pytest.mark.parametrize(
    ("values", "scene_ids", "message"),
    [
        ([], [], "empty"),
        ([1.0, 2.0], ["a"], "scene id"),
        ([1.0, float("nan")], ["a", "b"], "NaN"),
    ],
)
def test_bootstrap_rejects_bad_input(values: list, scene_ids: list, message: str) -> None:
    with pytest.raises(SavibenchError, match=message):
        bootstrap_ci(values, scene_ids)


def test_aggregate_reports_mean_and_interval_per_metric() -> None:
    outcomes = [
        outcome(episode_id=f"e{index}", scene_id=f"s{index % 3}", path_length=6.0 + index,
                success=index % 2 == 0)
        for index in range(12)
    ]
    records = [{"scene_id": item.scene_id, **episode_metrics(item)} for item in outcomes]
    summary = aggregate(records, seed=0)
    assert tuple(summary) == EPISODE_METRICS
    assert summary["success"]["mean"] == pytest.approx(0.5)
    expected_spl = np.mean([6.0 / (6.0 + index) for index in range(0, 12, 2)] + [0.0] * 6)
    assert summary["spl"]["mean"] == pytest.approx(expected_spl)
    for interval in summary.values():
        assert interval["ci_low"] <= interval["mean"] <= interval["ci_high"]
    assert summary["dtg"] == {"mean": 0.0, "ci_low": 0.0, "ci_high": 0.0}


def test_aggregate_names_a_record_missing_a_metric() -> None:
    records = [{"scene_id": "a", "episode_id": "e1", "spl": 0.5}, {"scene_id": "a", "episode_id": "e2"}]
    with pytest.raises(SavibenchError, match="e2"):
        aggregate(records)


def paired_inputs(n_episodes: int = 60) -> tuple[dict, dict, dict]:
    values, scene_ids = scene_data(6, n_episodes // 6, 0.5, seed=6)
    episodes = [f"ep{index}" for index in range(n_episodes)]
    agent = dict(zip(episodes, values, strict=True))
    scene_of = dict(zip(episodes, scene_ids, strict=True))
    return agent, scene_of, {episode: value - 1.0 for episode, value in agent.items()}


def test_paired_difference_of_an_agent_with_itself_is_exactly_zero() -> None:
    agent, scene_of, _ = paired_inputs()
    result = paired_difference(agent, agent, scene_of)
    assert (result.mean, result.ci_low, result.ci_high) == (0.0, 0.0, 0.0)
    assert not result.excludes_zero
    assert (result.n_episodes, result.n_scenes) == (60, 6)


def test_paired_difference_detects_a_constant_improvement() -> None:
    agent, scene_of, worse = paired_inputs()
    result = paired_difference(agent, worse, scene_of)
    assert result.mean == pytest.approx(1.0)
    assert result.excludes_zero


def test_paired_difference_uses_only_shared_episodes() -> None:
    a = {"e1": 1.0, "e2": 0.0, "e3": 1.0, "only_a": 100.0}
    b = {"e1": 0.0, "e2": 0.0, "e3": 0.0, "only_b": -100.0}
    scene_of = {"e1": "s1", "e2": "s1", "e3": "s2"}
    result = paired_difference(a, b, scene_of)
    assert result.mean == pytest.approx(2 / 3)
    assert (result.n_episodes, result.n_scenes) == (3, 2)


def test_paired_difference_ignores_dictionary_order() -> None:
    agent, scene_of, worse = paired_inputs()
    reordered = dict(reversed(list(agent.items())))
    assert paired_difference(agent, worse, scene_of) == paired_difference(reordered, worse, scene_of)


def test_paired_difference_without_shared_episodes_is_an_error() -> None:
    with pytest.raises(SavibenchError, match="share no episode"):
        paired_difference({"e1": 1.0}, {"e2": 1.0}, {"e1": "s", "e2": "s"})


def test_paired_difference_needs_the_scene_of_every_shared_episode() -> None:
    with pytest.raises(SavibenchError, match="'e1'"):
        paired_difference({"e1": 1.0}, {"e1": 0.0}, {})
