"""The observation diagnostics: ``savibench bench cues`` and ``savibench bench imitation``."""

import math

import numpy as np
import pytest
import torch

from savibench.bench.cues import HIGH_BAND, plot_cues, run_cue_bench
from savibench.bench.imitation import _Imitation, imitation_loss, run_imitation_bench
from savibench.bench.probe import (
    MOVES,
    QUADRANTS,
    bearing_quadrant,
    collect_sounding_steps,
    fit_probe,
    majority_baseline,
    run_probe_bench,
)
from savibench.errors import SavibenchError
from savibench.sim.audio import N_FFT, POOL, SAMPLE_RATE


def test_the_high_band_starts_at_3_khz():
    assert HIGH_BAND.start * POOL * SAMPLE_RATE / N_FFT == 3000.0


def test_cue_statistics_put_the_louder_ear_on_the_side_the_oracle_turns_to(tmp_path):
    r = run_cue_bench(task="unheard", split="test", episodes=4, steps=60, num_envs=4)
    assert r["steps"] == 240 and 0 < r["sounding"] <= 240
    left, right = r["ild_by_action"]["left"], r["ild_by_action"]["right"]
    assert left[0] > right[0] and r["d_prime"] > 1.0  # channel 0 is the left ear; measured 2.1 here
    assert math.isclose(sum(share for _, _, share in r["ild_bands"]), 1.0)
    assert sum(count for *_, count in r["level_by_distance"]) == r["sounding"]
    rooms = r["by_room"]
    assert rooms["goal area"]["steps"] + rooms["other areas"]["steps"] == rooms["all"]["steps"] == r["sounding"]
    assert math.isclose(sum(r["openings"].values()), 1.0)
    assert r["openings"]["0"] == rooms["goal area"]["steps"] / r["sounding"]
    assert plot_cues(r, tmp_path / "cues.png").stat().st_size > 10_000


def test_imitation_fits_the_oracle_on_a_fixed_rollout_and_reports_val_figures():
    run = _Imitation("chen", "unheard", "cpu", num_envs=2, split="train", episodes=1, seed=0, rollout_steps=32)
    rollout = run.rollout(mix=0.5)
    run.close()
    assert rollout["masks"][0].eq(0).all() and rollout["learn"].all()  # chen STOPs itself: every step is learnt
    optimizer = torch.optim.Adam(run.policy.parameters(), lr=1e-3)
    before = imitation_loss(run.policy, rollout).item()
    for _ in range(40):  # on g3's first train episode 20 steps reach 0.87x, 30 0.78x, 40 0.62x (g2's fit in 20)
        optimizer.zero_grad()
        imitation_loss(run.policy, rollout).backward()
        optimizer.step()
    assert imitation_loss(run.policy, rollout).item() < 0.8 * before
    r = run_imitation_bench(agent="chen", steps=64 * 2, num_envs=2, episodes=1, val_episodes=1)
    assert r["steps"] == 128 and r["updates"] == 1 and r["val_episodes"] == 1 and math.isfinite(r["final_loss"])
    assert r["agreement"]["sounding"]["steps"] + r["agreement"]["silent"]["steps"] == 2 * 64 * 4


def test_imitation_gives_a_perfect_stopping_agent_its_privileged_inputs_and_forced_stops():
    r = run_imitation_bench(agent="objectgoal", steps=64, num_envs=1, episodes=1, val_episodes=1)
    assert r["perfect_stopping"] and math.isfinite(r["final_loss"]) and r["final_loss"] < 10.0


def test_the_probe_labels_sounding_steps_and_finds_a_level_difference_that_is_there():
    steps = collect_sounding_steps("unheard", "test", 4, 30, num_envs=4)
    n = len(steps["action"])
    assert 0 < n <= 120 and steps["spectrogram"].shape == (n, 65, 26, 2)
    assert len(steps["quadrant"]) == n and set(steps["action"].tolist()) <= set(range(len(MOVES)))
    forward, rightward = np.array([3.0, 0.5, -4.0, 0.2, 2.0]), np.array([0.5, -3.0, 1.0, 5.0, 2.1])
    assert [QUADRANTS[q] for q in bearing_quadrant(forward, rightward)] == ["ahead", "left", "behind", "right",
                                                                          "right"]
    # Synthetic steps whose labels are written into the ears' levels: the probe must read them.
    generator = torch.Generator().manual_seed(0)

    def synthetic(count: int) -> dict[str, torch.Tensor]:
        action = torch.randint(0, 3, (count,), generator=generator)
        quadrant = torch.randint(0, 4, (count,), generator=generator)
        level = 0.01 * torch.rand(count, 65, 26, 2, generator=generator)
        level[..., 0] *= (1.0 + action.float()).view(-1, 1, 1)  # the left ear louder with each move index
        level[:, :20, :, 1] *= (1.0 + quadrant.float()).view(-1, 1, 1)  # the right ear's low band with the quadrant
        return {"spectrogram": torch.log1p(level), "action": action, "quadrant": quadrant}

    history = fit_probe(synthetic(2048), synthetic(512), epochs=6)
    assert history[-1]["action"] > 0.9 and history[-1]["quadrant"] > 0.9
    assert majority_baseline(torch.tensor([0, 1, 1, 2])) == 0.5


def test_bad_diagnostic_input_is_a_one_line_error():
    with pytest.raises(SavibenchError, match="does not train"):
        run_imitation_bench(agent="random", steps=64)
    with pytest.raises(SavibenchError, match="mix in"):
        run_imitation_bench(agent="chen", mix=2.0)
    with pytest.raises(SavibenchError, match="at least 1 step"):
        run_cue_bench(steps=0)
    with pytest.raises(SavibenchError, match="at least 1 step"):
        collect_sounding_steps("unheard", "test", 4, 0)
    with pytest.raises(SavibenchError, match="trains on the train split"):
        run_probe_bench(test_split="train")
