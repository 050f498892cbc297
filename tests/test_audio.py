"""Received audio per step and its spectrogram (savibench.sim.audio)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import fftconvolve

from savibench.errors import SavibenchError
from savibench.sim.audio import (
    SPECTROGRAM_SHAPE,
    WINDOW_SAMPLES,
    AudioRenderer,
    SoundSource,
    received_window,
    received_windows,
    spectrogram,
)

SECOND = WINDOW_SAMPLES


def _noise(seed: int, shape: tuple[int, ...]) -> np.ndarray:
    return np.random.default_rng(seed).standard_normal(shape).astype(np.float32)


def _decaying_rir(seed: int, length: int) -> np.ndarray:
    decay = np.exp(-np.arange(length) / (0.1 * SECOND))
    return (0.05 * _noise(seed, (2, length)) * decay).astype(np.float32)


def _official_spectrogram(binaural: np.ndarray) -> np.ndarray:
    """SoundSpaces' recipe, one ear at a time, with librosa and scikit-image."""
    librosa = pytest.importorskip("librosa")
    block_reduce = pytest.importorskip("skimage.measure").block_reduce
    ears = []
    for ear in binaural:
        magnitude = np.abs(librosa.stft(ear, n_fft=512, hop_length=160, win_length=400, pad_mode="constant"))
        ears.append(block_reduce(magnitude, block_size=(4, 4), func=np.mean))
    return np.log1p(np.stack(ears, axis=-1))


def _valid_convolution(history: np.ndarray, rir: np.ndarray) -> np.ndarray:
    return np.stack([fftconvolve(history.astype(np.float64), ear.astype(np.float64), "valid") for ear in rir])


def test_spectrogram_matches_librosa_and_scikit_image_on_random_audio():
    audio = _noise(0, (3, 2, SECOND)) * np.array([1.0, 0.2, 5.0], dtype=np.float32)[:, None, None]
    result = spectrogram(audio)
    assert result.shape == (3, *SPECTROGRAM_SHAPE)
    assert result.dtype == np.float32
    expected = np.stack([_official_spectrogram(binaural) for binaural in audio])
    np.testing.assert_allclose(result, expected, rtol=1e-4, atol=1e-7)


def test_spectrogram_matches_the_recipe_on_a_tone_and_on_partial_silence():
    tone = np.sin(2 * np.pi * 1000 * np.arange(SECOND) / SECOND)
    half_silent = _noise(1, (2, SECOND)) * (np.arange(SECOND) < SECOND // 2)
    audio = np.stack([np.stack([tone, 0.3 * tone]), half_silent]).astype(np.float32)
    expected = np.stack([_official_spectrogram(binaural) for binaural in audio])
    # Far from the tone, bins sit at float32 FFT rounding (~1e-7 of the peak): compare those absolutely.
    np.testing.assert_allclose(spectrogram(audio), expected, rtol=1e-4, atol=1e-5)


def test_left_ear_is_channel_zero():
    audio = np.stack([_noise(2, SECOND), np.zeros(SECOND, dtype=np.float32)])
    result = spectrogram(audio)
    assert result.shape == SPECTROGRAM_SHAPE
    assert np.all(result[..., 0] > 0)
    assert np.all(result[..., 1] == 0)


def test_spectrogram_keeps_leading_batch_dimensions():
    audio = _noise(3, (2, 3, 2, SECOND))
    result = spectrogram(audio)
    assert result.shape == (2, 3, *SPECTROGRAM_SHAPE)
    np.testing.assert_allclose(result[1, 2], spectrogram(audio[1, 2]), rtol=1e-6)


def test_spectrogram_rejects_audio_that_is_not_binaural_seconds():
    with pytest.raises(SavibenchError, match="expected"):
        spectrogram(np.zeros((2, SECOND // 2), dtype=np.float32))


@pytest.mark.parametrize("window_index", [0, 2])
def test_received_window_is_the_valid_convolution_with_the_clip_history(window_index):
    clip = _noise(4, 3 * SECOND)
    rir = _decaying_rir(5, 2500)
    # The 2499 samples before window 0 come from the clip's end: the sound has been playing.
    history = {
        0: np.concatenate([clip[-2499:], clip[:SECOND]]),
        2: clip[2 * SECOND - 2499 : 3 * SECOND],
    }[window_index]
    expected = _valid_convolution(history, rir)
    result = received_window(clip, window_index, rir)
    assert result.shape == (2, SECOND)
    np.testing.assert_allclose(result, expected, rtol=0, atol=1e-5 * np.abs(expected).max())


def test_rir_longer_than_the_clip_wraps_around_it_repeatedly():
    clip = _noise(6, SECOND)
    rir = _decaying_rir(7, 20000)
    history = np.tile(clip, 3)[-(SECOND + 19999) :]
    expected = _valid_convolution(history, rir)
    np.testing.assert_allclose(received_window(clip, 0, rir), expected, atol=1e-5 * np.abs(expected).max())


def test_impulse_rir_returns_the_clip_window():
    clip = _noise(8, 3 * SECOND)
    rir = np.array([[1.0], [0.5]], dtype=np.float32)
    result = received_window(clip, 1, rir)
    # Equal up to float32 FFT rounding.
    np.testing.assert_allclose(result[0], clip[SECOND : 2 * SECOND], rtol=0, atol=1e-5)
    np.testing.assert_allclose(result[1], 0.5 * clip[SECOND : 2 * SECOND], rtol=0, atol=1e-5)


@pytest.mark.parametrize("window_index", [0, 1])
def test_delayed_impulse_shifts_the_window_and_lets_earlier_samples_in(window_index):
    clip = _noise(9, 2 * SECOND)
    delay = 100
    rir = np.zeros((2, delay + 1), dtype=np.float32)
    rir[:, delay] = 1.0
    start = window_index * SECOND - delay
    expected = np.take(clip, np.arange(start, start + SECOND), mode="wrap")
    result = received_window(clip, window_index, rir)
    np.testing.assert_allclose(result, np.stack([expected, expected]), rtol=0, atol=1e-5)


def test_batched_received_windows_equal_one_at_a_time():
    clips = [_noise(10, 2 * SECOND), _noise(11, 3 * SECOND), _noise(12, SECOND)]
    rirs = [_decaying_rir(13, 1), _decaying_rir(14, 2500), _decaying_rir(15, SECOND)]
    windows = [1, 0, 4]
    batched = received_windows(clips, windows, rirs)
    for item, (clip, window, rir) in enumerate(zip(clips, windows, rirs, strict=True)):
        np.testing.assert_allclose(batched[item], received_window(clip, window, rir), rtol=1e-6, atol=1e-7)


CLIPS = {"toilet": _noise(20, 3 * SECOND), "door": _noise(21, 2 * SECOND)}
RIRS = {"near": _decaying_rir(22, 2500), "far": _decaying_rir(23, SECOND), "hall": _decaying_rir(24, 8000)}


def _renderer(rirs: dict) -> AudioRenderer:
    renderer = AudioRenderer(rir_for=lambda key: rirs[key])
    for clip_id, clip in CLIPS.items():
        renderer.add_clip(clip_id, clip)
    return renderer


def test_renderer_matches_the_functional_form():
    renderer = _renderer(RIRS)
    batch = [[SoundSource("toilet", 2, "far")], [SoundSource("door", 1, "near")]]
    batch.append([SoundSource("door", 2, "hall")])
    clips = [CLIPS["toilet"], CLIPS["door"], CLIPS["door"]]
    expected = received_windows(clips, [2, 1, 2], [RIRS["far"], RIRS["near"], RIRS["hall"]])
    np.testing.assert_allclose(renderer.received(batch), expected, rtol=1e-6, atol=1e-7)
    result = renderer.render(batch)
    assert result.shape == (3, *SPECTROGRAM_SHAPE)
    np.testing.assert_allclose(result, spectrogram(expected), rtol=1e-5)
    # Window 2 of the 2-s door clip is window 0: the clip plays cyclically.
    np.testing.assert_array_equal(result[2], renderer.render([[SoundSource("door", 0, "hall")]])[0])


def test_distractor_sums_linearly_and_no_source_is_silence():
    renderer = _renderer(RIRS)
    target, distractor = SoundSource("toilet", 1, "near"), SoundSource("door", 0, "far")
    mixed, silent, alone = renderer.received([[target, distractor], [], [distractor]])
    sum_of_parts = renderer.received([[target]])[0] + renderer.received([[distractor]])[0]
    np.testing.assert_allclose(mixed, sum_of_parts, rtol=1e-6, atol=1e-7)
    np.testing.assert_array_equal(silent, 0)
    np.testing.assert_allclose(alone, renderer.received([[distractor]])[0], rtol=1e-6, atol=1e-7)
    spectrograms = renderer.render([[target, distractor], []])
    np.testing.assert_allclose(spectrograms[0], spectrogram(sum_of_parts), rtol=1e-5)
    np.testing.assert_array_equal(spectrograms[1], 0)


def test_lru_caches_give_the_same_audio_as_no_cache():
    calls = {"cached": [], "uncached": []}

    def renderer(name: str, size: int) -> AudioRenderer:
        def rir_for(key):
            calls[name].append(key)
            return RIRS[key]

        built = AudioRenderer(rir_for=rir_for, rir_cache_size=size, segment_cache_size=size)
        built.add_clip("toilet", CLIPS["toilet"])
        return built

    cached, uncached = renderer("cached", 2), renderer("uncached", 0)
    steps = [["near", "far"], ["near", "far"], ["hall", "near"], ["far", "far"]]
    for step, keys in enumerate(steps):
        batch = [[SoundSource("toilet", step // 2 + env, key)] for env, key in enumerate(keys)]
        np.testing.assert_array_equal(cached.render(batch), uncached.render(batch))
    # "far" was evicted by "hall" and fetched again; a repeated key in one batch is fetched once.
    assert calls["cached"] == ["near", "far", "hall", "far"]
    assert calls["uncached"] == ["near", "far", "near", "far", "hall", "near", "far"]
    stats = cached.cache_stats()
    assert stats["rir_hits"] == 3 and stats["rir_cached"] == 2 and stats["segment_hits"] > 0


def test_full_caches_reusing_evicted_memory_still_give_the_same_audio():
    rooms = {name: _decaying_rir(30 + index, 2500) for index, name in enumerate("abc")}
    cached = AudioRenderer(rir_for=rooms.__getitem__, rir_cache_size=2, segment_cache_size=2)
    uncached = AudioRenderer(rir_for=rooms.__getitem__, rir_cache_size=0, segment_cache_size=0)
    for renderer in (cached, uncached):
        renderer.add_clip("toilet", CLIPS["toilet"])
    # The last batch reads "b" and "c" from the cache and evicts one of them to store "a".
    for keys in ["ab", "bc", "abc", "cab"]:
        batch = [[SoundSource("toilet", window, key)] for window, key in enumerate(keys)]
        np.testing.assert_array_equal(cached.render(batch), uncached.render(batch))
    assert cached.cache_stats()["rir_hits"] >= 4


def test_room_announced_for_a_batch_keeps_more_rir_spectra():
    rooms = {index: _decaying_rir(40 + index, 2500) for index in range(6)}
    calls = {"plain": 0, "roomy": 0}

    def renderer(name: str) -> AudioRenderer:
        def rir_for(key):
            calls[name] += 1
            return rooms[key]

        built = AudioRenderer(rir_for=rir_for, rir_cache_size=2)
        built.add_clip("toilet", CLIPS["toilet"])
        return built

    plain, roomy = renderer("plain"), renderer("roomy")
    roomy.make_room_for(1)
    roomy.make_room_for(0)  # a smaller batch takes no room away
    for _ in range(2):  # six RIRs in turn, twice: only the roomy cache still holds them the second time
        for key in rooms:
            np.testing.assert_array_equal(plain.render([[SoundSource("toilet", 0, key)]]),
                                          roomy.render([[SoundSource("toilet", 0, key)]]))
    assert calls == {"plain": 12, "roomy": 6}
    with pytest.raises(SavibenchError, match="cannot be negative"):
        roomy.make_room_for(-1)


def test_renderer_errors_name_the_input_and_the_fix():
    renderer = _renderer(RIRS | {"broken": np.zeros(SECOND, dtype=np.float32)})
    with pytest.raises(SavibenchError, match="unknown clip 'toilett'.*Did you mean 'toilet'"):
        renderer.render([[SoundSource("toilett", 0, "near")]])
    with pytest.raises(SavibenchError, match=r"rir_for\('broken'\) has shape \(16000,\)"):
        renderer.render([[SoundSource("toilet", 0, "broken")]])
    with pytest.raises(SavibenchError, match="whole seconds"):
        renderer.add_clip("short", np.zeros(SECOND + 1, dtype=np.float32))
    with pytest.raises(SavibenchError, match="already registered"):
        renderer.add_clip("toilet", np.zeros(SECOND, dtype=np.float32))
    renderer.add_clip("toilet", CLIPS["toilet"].copy())  # the same samples again: accepted
    assert renderer.has_clip("toilet") and not renderer.has_clip("short")
    with pytest.raises(SavibenchError, match="workers=0: the FFTs need at least 1 thread"):
        spectrogram(np.zeros((2, SECOND), dtype=np.float32), workers=0)


def _bursts(seed: int, seconds: int) -> np.ndarray:
    """Noise bursts of 0.1-0.5 s between silences, some a whole second long: windows that hold
    little besides the reverberation of earlier bursts, where a shortened RIR would show most."""
    rng = np.random.default_rng(seed)
    envelope = np.repeat(rng.random(seconds * 10) < 0.4, SECOND // 10).astype(np.float32)
    envelope[SECOND : 2 * SECOND] = 0.0
    return 0.3 * envelope * _noise(seed, seconds * SECOND)


def test_renderer_equals_the_recipe_on_rirs_of_a_real_home(cpu_test_scene):
    from savibench.sim.acoustics import SceneAcoustics

    scene, target = cpu_test_scene, cpu_test_scene.objects[0]
    acoustics = SceneAcoustics(scene)
    distance = scene.distances[target.view_points[0]]
    same_room = np.flatnonzero(scene.node_room == target.room)
    other_rooms = np.flatnonzero((scene.node_room != target.room) & np.isfinite(distance))
    nodes = [int(same_room[np.argmax(distance[same_room])]), int(other_rooms[np.argmax(distance[other_rooms])])]
    keys = [(node, heading) for node in nodes for heading in (0, 1)]
    clip = _bursts(50, 4)
    renderer = AudioRenderer(rir_for=lambda key: acoustics.rir(target.position, *key))
    renderer.add_clip("bursts", clip)
    windows = [0, 1, 2, 3]  # window 1 is silent: only the reverberation of window 0 is heard
    batch = [[SoundSource("bursts", window, key)] for key in keys for window in windows]
    result = renderer.render(batch)
    expected = []
    for key in keys:
        rir = acoustics.rir(target.position, *key).astype(np.float64)
        for window in windows:
            end = (window + 1) * SECOND
            history = np.take(clip, np.arange(end - (rir.shape[1] + SECOND - 1), end), mode="wrap")
            expected.append(_official_spectrogram(_valid_convolution(history, rir).astype(np.float32)))
    expected = np.stack(expected)
    assert expected[len(expected) // 2 :].max() > 0.05  # the far room is heard too
    np.testing.assert_allclose(result, expected, rtol=0, atol=1e-4)


def test_audio_bench_agrees_with_the_reference_recipe():
    from savibench.bench.audio_bench import run_audio_bench

    report = run_audio_bench(num_envs=2, repeats=2)
    assert report["matches_reference"] and report["max_relative_error"] <= 1e-4
    for name in ("reference", "savibench_miss", "savibench_typical", "savibench_hit"):
        assert report[f"{name}_ms"] > 0
