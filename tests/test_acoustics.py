"""The acoustics physics contract: the cues an agent hears must be the ones real rooms give.

Estimators: ITD by cross-correlating the ears over the direct sound after 16x upsampling (positive
when the left ear leads); ILD as the left/right energy ratio above 2 kHz over the first 3 ms after
the direct arrival; direct level as the RMS over +-0.5 ms around the direct arrival; T20 from
Schroeder backward integration, fitted from -5 to -25 dB and multiplied by 3.
"""

from __future__ import annotations

import numpy as np
import pyroomacoustics as pra
import pytest
import scipy.signal
import scipy.stats

from savibench.errors import SavibenchError
from savibench.sim.acoustics import (
    CROSSFADE_DISTANCE,
    EARLY_SPAN,
    RIR_LENGTH,
    SAMPLE_RATE,
    SPEED_OF_SOUND,
    SceneAcoustics,
    binaural_rir,
    eyring_t60,
)
from savibench.sim.layout import floor_plan_from_rooms
from savibench.sim.materials import MID_BANDS, band_t60, surface_absorption
from savibench.sim.scene import scene_from_plan
from savibench.sim.types import EAR_HEIGHT, HEADING_VECTORS, turn_left

UPSAMPLE = 16


def home(rooms, doors=(), height=3.0, absorption=0.2):
    """A hand-built scene: rooms as (type, (x0, y0, x1, y1)), doors by centre."""
    return scene_from_plan(floor_plan_from_rooms(list(rooms), list(doors), height, absorption), image_size=8)


def ears(scene, node: int) -> np.ndarray:
    """Position of the head centre above ``node``."""
    return scene.node_positions[node] + np.array([0.0, 0.0, EAR_HEIGHT])


def arrival_sample(scene, source, node: int) -> int:
    """Sample at which the straight-line sound from ``source`` reaches the head centre."""
    return round(np.linalg.norm(np.asarray(source) - ears(scene, node)) / SPEED_OF_SOUND * SAMPLE_RATE)


def itd_ms(rir: np.ndarray, at: int) -> float:
    """Interaural time difference in ms around sample ``at``; > 0 when the left ear leads."""
    window = rir[:, at - 24 : at + 24].astype(float)
    left, right = scipy.signal.resample(window, window.shape[1] * UPSAMPLE, axis=1)
    lags = scipy.signal.correlation_lags(len(left), len(right))
    allowed = np.abs(lags) <= 1.0e-3 * SAMPLE_RATE * UPSAMPLE
    lag = lags[allowed][np.argmax(scipy.signal.correlate(left, right)[allowed])]
    return -1000.0 * lag / (SAMPLE_RATE * UPSAMPLE)


def ild_db(rir: np.ndarray, at: int) -> float:
    """Left-minus-right level above 2 kHz over 3 ms from the leading ear's direct sound.

    ``at`` is the arrival at the head centre; the leading ear hears it up to 0.33 ms earlier.
    """
    lead = at - int(0.5e-3 * SAMPLE_RATE)  # half the largest ITD and the fractional-delay spread
    window = rir[:, lead : lead + int(3e-3 * SAMPLE_RATE)].astype(float)
    spectrum = np.fft.rfft(window, 512, axis=1)
    high = np.fft.rfftfreq(512, 1 / SAMPLE_RATE) > 2000
    energy = (np.abs(spectrum[:, high]) ** 2).sum(axis=1)
    return float(10 * np.log10(energy[0] / energy[1]))


def direct_level_db(rir: np.ndarray, at: int) -> float:
    """RMS level of both ears over +-0.5 ms around sample ``at``."""
    half = int(0.5e-3 * SAMPLE_RATE)
    return float(10 * np.log10(np.mean(rir[:, at - half : at + half + 1].astype(float) ** 2)))


def first_arrival(rir: np.ndarray) -> int:
    """First sample within 20 dB of the response's peak, in either ear."""
    magnitude = np.abs(rir).max(axis=0)
    return int(np.argmax(magnitude >= 0.1 * magnitude.max()))


def edc_db(rir: np.ndarray) -> np.ndarray:
    """Schroeder energy decay curve of both ears together, in dB re the total energy."""
    energy = (rir.astype(float) ** 2).sum(axis=0)
    remaining = np.cumsum(energy[::-1])[::-1]
    return 10 * np.log10(remaining / remaining[0])


def t20(rir: np.ndarray) -> float:
    """Reverberation time from the EDC's slope between -5 and -25 dB."""
    decay = edc_db(rir)
    fit = (decay <= -5) & (decay >= -25)
    slope = np.polyfit(np.arange(len(decay))[fit] / SAMPLE_RATE, decay[fit], 1)[0]
    return -60.0 / slope


def left_of(scene, node: int, heading: int, distance: float) -> np.ndarray:
    """A point at ear height ``distance`` metres to the left of a listener at ``node`` facing ``heading``."""
    facing = HEADING_VECTORS[heading]
    return ears(scene, node) + distance * np.array([-facing[1], facing[0], 0.0])


@pytest.fixture(scope="module")
def hall():
    """A single 12 x 7 m room with a 3 m ceiling: room for 1-8 m line of sight away from the walls."""
    return home([("living_room", (0, 0, 12, 7))])


def test_source_to_the_left_leads_and_is_louder_at_the_left_ear(hall) -> None:
    node = hall.node_at(5.5, 3.5)
    for side, sign in ((1.0, 1.0), (-1.0, -1.0)):  # left, then the mirror on the right
        source = left_of(hall, node, 0, side * 2.5)
        rir = binaural_rir(hall, source, node, 0)
        at = arrival_sample(hall, source, node)
        assert 0.4 <= sign * itd_ms(rir, at) <= 0.8
        assert sign * ild_db(rir, at) >= 3.0


@pytest.mark.parametrize("where", [(8.5, 3.5), (2.5, 3.5)], ids=["ahead", "behind"])
def test_source_on_the_median_plane_gives_no_interaural_difference(hall, where) -> None:
    node = hall.node_at(5.5, 3.5)
    source = (*where, EAR_HEIGHT)
    rir = binaural_rir(hall, source, node, 0)
    at = arrival_sample(hall, source, node)
    assert abs(itd_ms(rir, at)) <= 0.05
    assert abs(ild_db(rir, at)) <= 1.0


@pytest.mark.parametrize("heading", range(4))
def test_turning_left_brings_a_left_source_ahead(hall, heading: int) -> None:
    node = hall.node_at(5.5, 3.5)
    source = left_of(hall, node, heading, 2.5)
    at = arrival_sample(hall, source, node)
    assert itd_ms(binaural_rir(hall, source, node, heading), at) >= 0.4
    turned = binaural_rir(hall, source, node, turn_left(heading))
    assert abs(itd_ms(turned, at)) <= 0.05
    assert abs(ild_db(turned, at)) <= 1.0


def test_direct_level_falls_as_one_over_distance(hall) -> None:
    node = hall.node_at(1.5, 3.5)
    distances = np.arange(1.0, 9.0)
    levels = []
    for distance in distances:
        source = ears(hall, node) + np.array([distance, 0.0, 0.0])
        rir = binaural_rir(hall, source, node, 0)
        levels.append(direct_level_db(rir, arrival_sample(hall, source, node)))
    slope = np.polyfit(np.log10(distances), np.array(levels) / 20, 1)[0]
    assert -1.2 <= slope <= -0.8


@pytest.fixture(scope="module")
def two_rooms():
    """Living room and bedroom side by side; the only doorway is near the south end of their wall."""
    return home([("living_room", (0, 0, 6, 5)), ("bedroom", (6, 0, 10, 5))], doors=[(6.0, 1.5)])


def test_wall_blocks_the_direct_path_and_sound_arrives_later_through_the_door(two_rooms) -> None:
    node = two_rooms.node_at(4.5, 3.5)
    hidden = (7.5, 3.5, EAR_HEIGHT)  # 3 m away, straight line through the wall
    visible = (1.5, 3.5, EAR_HEIGHT)  # 3 m away in the same room
    at = arrival_sample(two_rooms, hidden, node)
    assert at == arrival_sample(two_rooms, visible, node)
    hidden_rir = binaural_rir(two_rooms, hidden, node, 0)
    visible_level = direct_level_db(binaural_rir(two_rooms, visible, node, 0), at)
    assert direct_level_db(hidden_rir, at) <= visible_level - 10.0
    assert first_arrival(hidden_rir) > at + 0.5e-3 * SAMPLE_RATE


def test_line_of_sight_through_an_open_doorway_matches_free_field(two_rooms) -> None:
    open_plan = home([("living_room", (0, 0, 10, 5))])
    node = two_rooms.node_at(2.5, 1.5)
    source = (8.5, 1.5, EAR_HEIGHT)  # the straight line runs through the doorway's centre line
    at = arrival_sample(two_rooms, source, node)
    through_door = direct_level_db(binaural_rir(two_rooms, source, node, 0), at)
    free_field = direct_level_db(binaural_rir(open_plan, source, open_plan.node_at(2.5, 1.5), 0), at)
    assert abs(through_door - free_field) <= 3.0


def _lateral_sine(scene, node: int, heading: int, point) -> float:
    """Sine of the lateral angle of a floor-plan ``point`` seen from ``node`` (> 0: to the right)."""
    facing = HEADING_VECTORS[heading]
    towards = np.asarray(point, dtype=float) - scene.node_positions[node, :2]
    return float(towards @ np.array([facing[1], -facing[0]]) / np.linalg.norm(towards))


def test_occluded_sources_are_heard_from_the_direction_of_the_doorway(cpu_test_scene) -> None:
    scene = cpu_test_scene
    acoustics = SceneAcoustics(scene)
    rng = np.random.default_rng(5)
    one_door = {room.id: door for room in scene.rooms
                if len(doors := [d for d in scene.doorways if room.id in d.rooms]) == 1 for door in doors}
    agree = total = 0
    while total < 60:
        node, source_node = rng.integers(scene.num_nodes, size=2)
        heading = rng.integers(4)
        room = int(scene.node_room[node])
        if room not in one_door or scene.node_room[source_node] == room:
            continue
        lateral = _lateral_sine(scene, node, heading, one_door[room].center)
        if abs(lateral) < np.sin(np.radians(30)):
            continue
        rir = acoustics.rir(ears(scene, source_node), node, heading)
        total += 1
        agree += np.sign(itd_ms(rir, first_arrival(rir))) == -np.sign(lateral)
    assert agree / total >= 0.8


def test_every_reachable_node_hears_a_sounding_target(cpu_test_scene) -> None:
    scene = cpu_test_scene
    acoustics = SceneAcoustics(scene)
    target = scene.objects[0]
    reachable = np.nonzero(np.isfinite(scene.distances[target.view_points[0]]))[0]
    # Noise floor: -60 dB re the energy of the same source heard at 1 m in free field.
    energy = [float((acoustics.rir(target.position, int(node), 0).astype(float) ** 2).sum())
              for node in reachable]
    assert min(energy) >= 1e-6


def test_early_energy_falls_with_geodesic_distance(cpu_test_scene) -> None:
    scene = cpu_test_scene
    acoustics = SceneAcoustics(scene)
    rng = np.random.default_rng(11)
    pairs = rng.integers(scene.num_nodes, size=(80, 2))
    early = []
    for source_node, node in pairs:
        rir = acoustics.rir(ears(scene, source_node) - [0, 0, 0.5], int(node), int(rng.integers(4)))
        start = first_arrival(rir)
        early.append(float((rir[:, start : start + int(0.05 * SAMPLE_RATE)].astype(float) ** 2).sum()))
    rho = scipy.stats.spearmanr(scene.distances[pairs[:, 0], pairs[:, 1]], early).statistic
    assert rho <= -0.6


ROOMS = [((4, 3), 0.05), ((6, 5), 0.15), ((9, 7), 0.4), ((3, 8), 0.25)]


@pytest.mark.parametrize(("size", "absorption"), ROOMS, ids=[f"{w}x{d}-a{a}" for (w, d), a in ROOMS])
def test_reverberation_time_matches_eyring_and_the_tail_continues_the_early_decay(size, absorption) -> None:
    """Acoustics a2: the T60 per octave band is Eyring's for the furnished surfaces' mean absorption with
    air absorption (a1 had one broadband absorption), measured by Schroeder per band; the hand-over
    checks use the mid band's rate."""
    width, depth = size
    scene = home([("living_room", (0, 0, width, depth))], height=2.7, absorption=absorption)
    acoustics = SceneAcoustics(scene)
    room = acoustics.rooms[0]
    node, source = scene.node_at(0.5, 0.5), (min(width, 4) - 0.7, min(depth, 4) - 0.6, 1.1)
    # Close enough that the room's own hand-over distance applies, not the long-room extension.
    assert np.linalg.norm(np.array(source) - ears(scene, node)) + EARLY_SPAN < room.handover_distance
    rir = acoustics.rir(source, node, 1)
    volume, surface = width * depth * 2.7, 2 * (width * depth + 2.7 * (width + depth))
    faces = {"west": depth * 2.7, "east": depth * 2.7, "south": width * 2.7, "north": width * 2.7,
             "floor": width * depth, "ceiling": width * depth}
    by_face = surface_absorption(scene.rooms[0], ())
    mean_absorption = sum(area * by_face[name] for name, area in faces.items()) / surface
    air = np.array(pra.parameters.Physics().get_air_absorption()["coeffs"])
    assert room.t60 == pytest.approx(eyring_t60(volume, surface, mean_absorption, air))
    measured = band_t60(rir)
    assert measured[list(MID_BANDS)].mean() == pytest.approx(room.mid_t60, rel=0.3)
    assert measured[5] == pytest.approx(room.t60[5], rel=0.3)  # 4 kHz
    predicted = room.mid_t60
    # Across the hand-over the EDC drops by what the decay rate predicts, within 6 dB: no jump, no gap.
    decay = edc_db(rir)
    before = int((room.handover_distance - CROSSFADE_DISTANCE) / SPEED_OF_SOUND * SAMPLE_RATE) - 160
    after = int(room.handover_distance / SPEED_OF_SOUND * SAMPLE_RATE) + 160
    expected_drop = 60.0 * (after - before) / SAMPLE_RATE / predicted
    assert abs((decay[before] - decay[after]) - expected_drop) <= 6.0
    # Just after the hand-over the level is the statistical one, 4 pi c / V exp(-13.8 t / T60), within 6 dB.
    late = np.arange(after, after + int(0.02 * SAMPLE_RATE))
    statistical = (4 * np.pi * SPEED_OF_SOUND / volume * np.exp(-13.8 * late / SAMPLE_RATE / predicted)).sum()
    heard = (rir[:, late].astype(float) ** 2).sum() / 2 * SAMPLE_RATE
    assert abs(10 * np.log10(heard / statistical)) <= 6.0


def test_rirs_are_deterministic_and_cached_precomputation_matches(two_rooms, tmp_path) -> None:
    source, node = (8.2, 3.1, 0.9), two_rooms.node_at(1.5, 3.5)
    first = SceneAcoustics(two_rooms)
    rir = first.rir(source, node, 2)
    assert rir.shape == (2, RIR_LENGTH) and rir.dtype == np.float32
    assert np.array_equal(rir, first.rir(source, node, 2))
    assert np.array_equal(rir, SceneAcoustics(two_rooms).rir(source, node, 2))
    path = first.save(tmp_path / "acoustics.npz")
    assert np.array_equal(rir, SceneAcoustics.load(two_rooms, path).rir(source, node, 2))
    missing = tmp_path / "built-on-first-load.npz"
    assert np.array_equal(rir, SceneAcoustics.load(two_rooms, missing).rir(source, node, 2))
    assert missing.exists()
    assert np.array_equal(rir, binaural_rir(two_rooms, source, node, 2))
    assert not np.array_equal(rir, first.rir(source, node, 1))


def test_rirs_rendered_together_equal_those_rendered_one_at_a_time(cpu_test_scene) -> None:
    """A batch (as a vector env asks for) renders each RIR bit for bit as alone, whatever else is in it:
    fails when an early response's padding depends on the batch (BLAS then sums it differently)."""
    scene = cpu_test_scene
    rng = np.random.default_rng(5)
    requests = [(ears(scene, int(source)) - [0, 0, 0.5], int(node), int(heading))
                for source, node, heading in zip(rng.integers(scene.num_nodes, size=40),
                                                 rng.integers(scene.num_nodes, size=40), rng.integers(4, size=40),
                                                 strict=True)]
    together = SceneAcoustics(scene).rirs(requests)
    alone = SceneAcoustics(scene)
    assert all(np.array_equal(rir, alone.rir(*request)) for rir, request in zip(together, requests, strict=True))


def test_bad_pose_or_source_is_a_one_line_error_naming_the_allowed_range(two_rooms) -> None:
    last = two_rooms.num_nodes - 1
    with pytest.raises(SavibenchError, match=rf"node {last + 1}.*allowed 0\.\.{last}"):
        binaural_rir(two_rooms, (1.0, 1.0, 1.0), last + 1, 0)
    with pytest.raises(SavibenchError, match=r"heading 4.*allowed 0, 1, 2, 3"):
        binaural_rir(two_rooms, (1.0, 1.0, 1.0), 0, 4)
    with pytest.raises(SavibenchError, match=r"outside every room.*allowed x in 0\.\.10"):
        binaural_rir(two_rooms, (11.0, 1.0, 1.0), 0, 0)
