"""The physics contract of acoustics v2: openings that radiate the far room's reverberation, ears that
tell front from back, and furnished rooms whose reverberation falls with frequency.

Each test was run against a deliberately broken model (named in its docstring) and failed there.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_acoustics import arrival_sample, ears, home

from savibench.sim.acoustics import SAMPLE_RATE, binaural_rir


def band_energy_db(rir: np.ndarray, at: int, low: float, high: float) -> float:
    """Energy of both ears between ``low`` and ``high`` Hz over the 3 ms of direct sound from ``at``."""
    window = rir[:, at - 8 : at + 40].astype(float)
    spectrum = np.fft.rfft(window, 512, axis=1)
    frequency = np.fft.rfftfreq(512, 1 / SAMPLE_RATE)
    return float(10 * np.log10((np.abs(spectrum[:, (frequency >= low) & (frequency < high)]) ** 2).sum()))


@pytest.fixture(scope="module")
def hall():
    """A single 12 x 7 m room with a 3 m ceiling."""
    return home([("living_room", (0, 0, 12, 7))])


@pytest.mark.parametrize("distance", [1.5, 3.5])
def test_a_source_ahead_and_its_mirror_behind_differ_above_4_khz(hall, distance: float) -> None:
    """Brown & Duda's pinna echoes arrive later ahead than behind: 4-8 kHz differs by 3 dB (behind brighter),
    2-4 kHz by 4 dB (ahead brighter). Fails (0 dB) with the pinna switched off (``PINNA_ARRIVALS = 0``)."""
    node = hall.node_at(5.5, 3.5)
    ahead, behind = ears(hall, node) + [distance, 0.0, 0.0], ears(hall, node) - [distance, 0.0, 0.0]
    at = arrival_sample(hall, ahead, node)
    for heading, sign in ((0, 1.0), (2, -1.0)):  # turning round swaps ahead and behind
        front, back = binaural_rir(hall, ahead, node, heading), binaural_rir(hall, behind, node, heading)
        assert sign * (band_energy_db(back, at, 4000, 8000) - band_energy_db(front, at, 4000, 8000)) >= 2.0
        assert sign * (band_energy_db(front, at, 2000, 4000) - band_energy_db(back, at, 2000, 4000)) >= 2.0
