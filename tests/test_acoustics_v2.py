"""The physics contract of acoustics v2: openings that radiate the far room's reverberation, ears that
tell front from back, and furnished rooms whose reverberation falls with frequency.

Each test was run against a deliberately broken model (named in its docstring) and failed there.
"""

from __future__ import annotations

import numpy as np
import pytest
from test_acoustics import arrival_sample, ears, first_arrival, home

from savibench.bench.reverb import room_reverberation
from savibench.sim.acoustics import SAMPLE_RATE, SceneAcoustics, binaural_rir
from savibench.sim.layout import floor_plan_from_rooms
from savibench.sim.materials import MID_BANDS, OCTAVE_BANDS
from savibench.sim.scene import scene_from_plan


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


def next_rooms(far: str = "bathroom", door=None, opening=None):
    """A well-furnished bedroom (x 0-6) beside a room of type ``far`` (x 6-12), joined on x = 6 at y 2-3
    by a 1 m door or a wider opening centred there."""
    plan = floor_plan_from_rooms([("bedroom", (0, 0, 6, 6)), (far, (6, 0, 12, 6))], [door] if door else [], 3.0,
                                 0.4, openings=[opening] if opening else [])
    return scene_from_plan(plan, image_size=8)


def late_energy_db(rir: np.ndarray, after: float = 0.05) -> np.ndarray:
    """(left, right) energy in dB from ``after`` seconds past the first arrival to the end."""
    start = first_arrival(rir) + int(after * SAMPLE_RATE)
    return 10 * np.log10((rir[:, start:].astype(float) ** 2).sum(axis=1))


HIDDEN_SOURCE = (10.5, 5.5, 1.2)  # in the far room's corner, out of sight through either opening


@pytest.mark.parametrize("where", [(3.5, 2.5), (2.5, 4.5)])
def test_a_3_m_opening_passes_about_three_times_the_reverberation_of_a_1_m_door(where) -> None:
    """The far room's reverberation comes through in proportion to the solid angle of the opening: 3 m x 3 m
    against 1 m x 2.1 m gives 10 log10(3) +- 3 dB of late energy (measured 4.2 and 3.3 dB). Fails with the
    openings' reverberation off (-0.2 and -1.0 dB) or with a solid angle that ignores the opening (0.0, -0.5)."""
    door, opening = next_rooms(door=(6.0, 2.5)), next_rooms(opening=(6.0, 2.5, 3))
    levels = [late_energy_db(SceneAcoustics(scene).rir(HIDDEN_SOURCE, scene.node_at(*where), 1))
              for scene in (door, opening)]
    gain = 10 * np.log10(np.sum(10 ** (levels[1] / 10)) / np.sum(10 ** (levels[0] / 10)))
    assert abs(gain - 10 * np.log10(3)) <= 3.0


def test_a_livelier_far_room_sends_more_reverberation_through_the_door() -> None:
    """A tiled bathroom beyond the door instead of a bedroom: +2.8 dB of late energy at the ear facing the door
    (the listener's own room unchanged). Fails (-0.1 dB) with the openings' reverberation off."""
    where = (3.5, 2.5)  # facing +y, the door on the x = 6 wall is to the right
    levels = [late_energy_db(SceneAcoustics(scene).rir(HIDDEN_SOURCE, scene.node_at(*where), 1))[1]
              for scene in (next_rooms("bedroom", door=(6.0, 2.5)), next_rooms("bathroom", door=(6.0, 2.5)))]
    assert levels[1] - levels[0] >= 1.5


def test_furnished_rooms_reverberate_like_homes_and_bathrooms_are_livelier(cpu_test_scene) -> None:
    """Schroeder T60 per room of a generated home, as the acoustics issue states its targets: over the living
    rooms and bedrooms, median mid-band T60 (500 Hz - 1 kHz) 0.35-0.50 s, 90th percentile at most 0.6 s, and 4 kHz
    at 0.6-0.8 of the mid band (median); every bathroom above the home's median room. (A heavily furnished room may
    fall outside on its own: g4's cpu-test-00 has a living room at 0.49 and a bedroom at 0.67 s.) Fails with flat
    (frequency-independent) absorption: 4 kHz / mid about 1."""
    measured = room_reverberation(cpu_test_scene)
    mid = {k: float(t60[list(MID_BANDS)].mean()) for k, (_, t60) in enumerate(measured)}
    median = np.median(list(mid.values()))
    lived_in = [k for k, (kind, _) in enumerate(measured) if kind in ("living_room", "bedroom")]
    ratios = [measured[k][1][OCTAVE_BANDS.index(4000)] / mid[k] for k in lived_in]
    assert 0.35 <= np.median([mid[k] for k in lived_in]) <= 0.50
    assert np.percentile([mid[k] for k in lived_in], 90) <= 0.6
    assert 0.6 <= np.median(ratios) <= 0.8
    assert all(mid[k] > median for k, (kind, _) in enumerate(measured) if kind == "bathroom")


def test_leaderboard_flags_listening_entries_made_on_older_acoustics() -> None:
    """A listening agent's entry from acoustics a1 stays on the board but says so; Random, which does not
    listen, and an entry made on the current acoustics are not flagged. Fails without the flag (checked)."""
    import json
    from pathlib import Path

    from savibench.leaderboard import board_markdown
    from savibench.sim.acoustics import ACOUSTICS_VERSION

    shipped = {e["agent"]: e for e in json.loads((Path(__file__).parents[1] / "leaderboards" / "unheard.json")
                                                 .read_text())["entries"]}
    heard_before = {k: v for k, v in shipped["gan"].items() if k != "acoustics_version"}  # as boards before a2 ...
    heard_before["listens"] = True  # ... recorded it: without the acoustics, so a1
    heard_now = dict(shipped["gan"], agent="later", listens=True, acoustics_version=ACOUSTICS_VERSION)
    deaf = {k: v for k, v in shipped["random"].items() if k not in ("listens", "acoustics_version")}
    table = board_markdown({"task": "unheard", "entries": [heard_before, heard_now, deaf]})
    rows = {line.split(" | ")[1].split()[0]: line for line in table.splitlines() if line.startswith("| ")}
    assert f"listens, made on acoustics a1, not {ACOUSTICS_VERSION}" in rows["gan"]
    assert "made on acoustics" not in rows["later"]
    assert "made on acoustics" not in rows["random+perfect-stopping"]  # found installed, reads no spectrogram
