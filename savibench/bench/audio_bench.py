"""Benchmark: one sounding env step's audio, savibench's batched path against SoundSpaces' recipe.

The reference does what the official code does per env and per step: for each env, the clip
segment (the window plus the RIR's history, cyclic) is convolved per ear with
``scipy.signal.fftconvolve(..., mode='valid')`` and each ear's spectrogram is computed on its own
(``librosa.stft`` + scikit-image ``block_reduce`` when they are installed, else the same steps per
ear with numpy framing and scipy.fft). savibench renders the whole batch with
:class:`savibench.sim.audio.AudioRenderer` in three cache states:

- ``miss``: every RIR key is new at every step and no clip segment is cached (worst case);
- ``typical``: every RIR key is new (agents rarely revisit a pose) but clip segments are cached
  (a few clips and windows are shared by all episodes);
- ``hit``: RIR spectra and clip segments are all cached.

All paths see the same clips and RIRs (1-s decaying noise, seeded), run on one thread, and their
spectrograms are checked against the reference. Run it with::

    python -c "from savibench.bench.audio_bench import run_audio_bench; print(run_audio_bench())"
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator

import numpy as np
import scipy.fft
import scipy.signal
from numpy.lib.stride_tricks import sliding_window_view

from savibench.errors import SavibenchError
from savibench.sim.audio import (
    HOP_LENGTH,
    N_FFT,
    POOL,
    SAMPLE_RATE,
    WIN_LENGTH,
    WINDOW_SAMPLES,
    AudioRenderer,
    SoundSource,
    spectrogram,
)

_N_CLIPS = 4
_CLIP_WINDOWS = 8
_RIR_SECONDS = 1.0
_T60_SECONDS = 0.6
_ROUNDS = 4


def run_audio_bench(num_envs: int = 16, repeats: int = 20, seed: int = 0) -> dict[str, object]:
    """Time one sounding step for ``num_envs`` envs; return median ms per step, speed-ups and error.

    The ``repeats`` timed steps are split into a few rounds; in each round every path runs one
    untimed warm-up step and then its steps back to back, as an env would, so that load from other
    processes on a shared machine falls on all paths alike.
    The error is the largest ``|savibench - reference| / max(|reference|, 1e-3)`` over every bin of
    every step and cache state: bins below 1e-3 (the corner block, where one Nyquist bin of the
    half-empty last frame is averaged with 15 padding zeros) are compared absolutely, since the
    float32 rounding of either convolution is about 1e-8 there. The spectrograms match when both
    errors are at most 1e-4 (the absolute one in the log1p domain is the observation contract).
    """
    if num_envs < 1 or repeats < 1:
        raise SavibenchError(f"num_envs={num_envs} and repeats={repeats}: both must be at least 1.")
    rng = np.random.default_rng(seed)
    clips = {f"clip{index}": _synthetic_clip(rng) for index in range(_N_CLIPS)}
    rir_pool = _decaying_noise_rirs(rng, 2 * num_envs)
    offsets = rng.integers(0, _CLIP_WINDOWS, size=num_envs)
    envs = range(num_envs)
    clip_ids = [f"clip{env % _N_CLIPS}" for env in envs]
    reference_name, ear_spectrogram = _reference_spectrogram()

    def pool_index(step: int, env: int) -> int:
        return (step * num_envs + env) % len(rir_pool)

    def batch(step: int, key_by_pool_index: bool) -> list[list[SoundSource]]:
        """Step ``step`` of every env; RIR keys are new at every step unless keyed by pool index."""
        windows = [int((offsets[env] + step) % _CLIP_WINDOWS) for env in envs]
        keys = [pool_index(step, env) if key_by_pool_index else (step, env) for env in envs]
        return [[SoundSource(clip_ids[env], windows[env], keys[env])] for env in envs]

    def reference_step(step: int) -> np.ndarray:
        sources = [env_sources[0] for env_sources in batch(step, True)]
        rirs = [rir_pool[source.rir_key] for source in sources]
        windows = [source.window_index for source in sources]
        return _reference_step(clip_ids, windows, rirs, clips, ear_spectrogram)

    renderers = {
        "miss": AudioRenderer(lambda key: rir_pool[pool_index(*key)], segment_cache_size=0),
        "typical": AudioRenderer(lambda key: rir_pool[pool_index(*key)]),
        "hit": AudioRenderer(lambda index: rir_pool[index], rir_cache_size=len(rir_pool)),
    }
    for renderer in renderers.values():
        for clip_id, clip in clips.items():
            renderer.add_clip(clip_id, clip)
    _warm_caches(renderers["typical"], renderers["hit"], clips, len(rir_pool))
    waves = {step: renderers["hit"].received(batch(step, True)) for step in range(-_ROUNDS, repeats)}
    def render_step(name: str) -> Callable[[int], np.ndarray]:
        return lambda step: renderers[name].render(batch(step, key_by_pool_index=name == "hit"))

    paths = {
        "reference": reference_step,
        **{name: render_step(name) for name in renderers},
        "spectrogram": lambda step: spectrogram(waves[step]),
    }
    with _single_thread() as threads_pinned:
        outputs, median_ms = _run_rounds(paths, repeats)

    expected = outputs["reference"]
    errors = [_errors(outputs[name][step], expected[step]) for name in renderers for step in expected]
    max_relative_error, max_absolute_error = (max(values) for values in zip(*errors, strict=True))
    reference_ms = median_ms["reference"]
    return {
        "num_envs": num_envs,
        "repeats": repeats,
        "threads_pinned": threads_pinned,
        "reference": reference_name,
        "reference_ms": round(reference_ms, 3),
        **{f"savibench_{name}_ms": round(median_ms[name], 3) for name in renderers},
        **{f"speedup_{name}": round(reference_ms / median_ms[name], 2) for name in renderers},
        "savibench_spectrogram_only_ms": round(median_ms["spectrogram"], 3),
        "max_relative_error": float(f"{max_relative_error:.3g}"),
        "max_absolute_error": float(f"{max_absolute_error:.3g}"),
        "matches_reference": max_relative_error <= 1e-4 and max_absolute_error <= 1e-4,
    }


def _synthetic_clip(rng: np.random.Generator) -> np.ndarray:
    """Noise bursts under a slow random envelope: a stand-in for a recorded object sound."""
    samples = _CLIP_WINDOWS * WINDOW_SAMPLES
    envelope = np.repeat(rng.uniform(0.05, 1.0, size=samples // 800), 800)
    return (0.3 * envelope * rng.standard_normal(samples)).astype(np.float32)


def _decaying_noise_rirs(rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` binaural RIRs (count, 2, L): noise decaying by 60 dB over the T60, unit energy."""
    length = int(_RIR_SECONDS * SAMPLE_RATE)
    decay = np.exp(-3 * np.log(10) * np.arange(length) / (_T60_SECONDS * SAMPLE_RATE))
    rirs = rng.standard_normal((count, 2, length)) * decay
    return (rirs / np.linalg.norm(rirs, axis=-1, keepdims=True)).astype(np.float32)


def _warm_caches(typical: AudioRenderer, hit: AudioRenderer, clips: dict, pool_size: int) -> None:
    """Cache every clip segment in both renderers and every RIR spectrum in ``hit``."""
    segments = [SoundSource(clip_id, window, 0) for clip_id in clips for window in range(_CLIP_WINDOWS)]
    hit.received([[source] for source in segments])
    typical.received([[SoundSource(s.clip_id, s.window_index, (-1 - _ROUNDS, 0))] for s in segments])
    hit.received([[SoundSource("clip0", 0, key)] for key in range(pool_size)])


def _reference_step(clip_ids, windows, rirs, clips, ear_spectrogram) -> np.ndarray:
    """SoundSpaces' per-step recipe, one env and one ear at a time: (B, 65, 26, 2)."""
    spectrograms = []
    for clip_id, window, rir in zip(clip_ids, windows, rirs, strict=True):
        history = np.arange(window * WINDOW_SAMPLES - (rir.shape[1] - 1), (window + 1) * WINDOW_SAMPLES)
        segment = np.take(clips[clip_id], history, mode="wrap")
        ears = [scipy.signal.fftconvolve(segment, rir[ear], mode="valid") for ear in range(2)]
        spectrograms.append(np.stack([ear_spectrogram(ear) for ear in ears], axis=-1))
    return np.stack(spectrograms)


def _reference_spectrogram() -> tuple[str, Callable[[np.ndarray], np.ndarray]]:
    """The per-ear spectrogram the reference uses, and its name."""
    try:
        import librosa
        from skimage.measure import block_reduce
    except ImportError:
        return "per-ear numpy framing + scipy.fft.rfft + numpy block mean", _scipy_ear_spectrogram

    def librosa_ear_spectrogram(ear: np.ndarray) -> np.ndarray:
        stft = librosa.stft(
            ear, n_fft=N_FFT, hop_length=HOP_LENGTH, win_length=WIN_LENGTH, pad_mode="constant"
        )
        return np.log1p(block_reduce(np.abs(stft), block_size=(POOL, POOL), func=np.mean))

    return "librosa.stft + skimage block_reduce, per env and ear", librosa_ear_spectrogram


def _scipy_ear_spectrogram(ear: np.ndarray) -> np.ndarray:
    """One ear the librosa way without librosa: centred 512-sample frames, padded Hann, 4x4 mean."""
    window = np.zeros(N_FFT)
    start = (N_FFT - WIN_LENGTH) // 2
    window[start : start + WIN_LENGTH] = scipy.signal.get_window("hann", WIN_LENGTH)
    padded = np.pad(ear, N_FFT // 2)
    frames = sliding_window_view(padded, N_FFT)[::HOP_LENGTH]
    magnitude = np.abs(scipy.fft.rfft(frames * window, axis=-1)).T
    rows, cols = (-(-size // POOL) * POOL for size in magnitude.shape)
    blocks = np.pad(magnitude, [(0, rows - magnitude.shape[0]), (0, cols - magnitude.shape[1])])
    return np.log1p(blocks.reshape(rows // POOL, POOL, cols // POOL, POOL).mean(axis=(1, 3)))


def _errors(result: np.ndarray, expected: np.ndarray) -> tuple[float, float]:
    """Largest relative error (with a floor of 1e-3 on the reference) and largest absolute error."""
    difference = np.abs(result - expected)
    return float(np.max(difference / np.maximum(np.abs(expected), 1e-3))), float(np.max(difference))


def _run_rounds(
    paths: dict[str, Callable[[int], np.ndarray]], repeats: int
) -> tuple[dict[str, dict[int, np.ndarray]], dict[str, float]]:
    """Run every path on steps ``0..repeats-1``; return the outputs and the median ms per path.

    Round ``r`` first runs warm-up step ``-1 - r`` of each path, untimed.
    """
    outputs: dict[str, dict[int, np.ndarray]] = {name: {} for name in paths}
    seconds: dict[str, list[float]] = {name: [] for name in paths}
    for round_index, steps in enumerate(np.array_split(np.arange(repeats), _ROUNDS)):
        for name, step_audio in paths.items():
            step_audio(-1 - round_index)
            for step in steps.tolist():
                start = time.perf_counter()
                outputs[name][step] = step_audio(step)
                seconds[name].append(time.perf_counter() - start)
    return outputs, {name: 1e3 * float(np.median(times)) for name, times in seconds.items()}


@contextlib.contextmanager
def _single_thread() -> Iterator[bool]:
    """Limit BLAS/OpenMP pools to one thread (scipy.fft already runs with workers=1)."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        yield False
        return
    with threadpool_limits(limits=1):
        yield True


if __name__ == "__main__":
    print(run_audio_bench())
