"""The observation diagnostics: ``savibench bench cues`` and ``savibench bench imitation``."""

import math

import pytest

from savibench.bench.cues import plot_cues, run_cue_bench
from savibench.bench.imitation import run_imitation_bench
from savibench.errors import SavibenchError


def test_cue_statistics_put_the_louder_ear_on_the_side_the_oracle_turns_to(tmp_path):
    r = run_cue_bench(task="unheard", split="test", episodes=4, steps=60, num_envs=4)
    assert r["steps"] == 240 and 0 < r["sounding"] <= 240
    left, right = r["ild_by_action"]["left"], r["ild_by_action"]["right"]
    assert left[0] > right[0] and r["d_prime"] > 0  # channel 0 is the left ear
    assert math.isclose(sum(share for _, _, share in r["ild_bands"]), 1.0)
    assert sum(count for *_, count in r["level_by_distance"]) == r["sounding"]
    rooms = r["by_room"]
    assert rooms["goal room"]["steps"] + rooms["other rooms"]["steps"] == rooms["all"]["steps"] == r["sounding"]
    assert plot_cues(r, tmp_path / "cues.png").stat().st_size > 10_000


def test_imitation_reports_agreement_and_val_navigation():
    r = run_imitation_bench(agent="chen", steps=64 * 2, num_envs=2, episodes=1, val_episodes=1)
    assert r["steps"] == 128 and r["updates"] == 1 and r["val_episodes"] == 1
    assert math.isfinite(r["final_loss"]) and 0.0 <= r["success"] <= 1.0
    figures = r["agreement"]["sounding"]
    assert figures["steps"] + r["agreement"]["silent"]["steps"] == 2 * 64 * 4
    assert 0.0 <= figures["accuracy"] <= 1.0 and figures["majority"] >= 0.25


def test_imitation_of_an_agent_that_does_not_train_is_a_one_line_error():
    with pytest.raises(SavibenchError, match="does not train"):
        run_imitation_bench(agent="random", steps=64)
