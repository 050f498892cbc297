"""Building blocks for synthesising the default sound bank (no sound database is reachable).

Filtered and spectrally shaped noise, decaying modes of struck bodies, pitch glides, water bubbles,
sparse clicks and friction (stick-slip) pulse trains, plus helpers to lay events out in a track,
all with numpy and scipy.signal. Every random choice comes from the ``numpy.random.Generator``
passed in, so a seed fixes the result. The generators that use these live in
:mod:`savibench.sim.category_sounds` and :mod:`savibench.sim.distractor_sounds`.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal

SAMPLE_RATE = 16_000
Rng = np.random.Generator


def samples(seconds: float) -> int:
    """Number of samples in ``seconds`` of audio."""
    return max(1, int(round(seconds * SAMPLE_RATE)))


def times(seconds: float) -> np.ndarray:
    """Sample instants (s) of a clip ``seconds`` long."""
    return np.arange(samples(seconds)) / SAMPLE_RATE


def silence(seconds: float) -> np.ndarray:
    """An all-zero track to add events into."""
    return np.zeros(samples(seconds))


def place(track: np.ndarray, event: np.ndarray, at: float, gain: float = 1.0) -> None:
    """Add ``event`` into ``track`` starting at ``at`` seconds; what runs past the end is dropped."""
    start = samples(at) if at > 0 else 0
    stop = min(track.size, start + event.size)
    if stop > start:
        track[start:stop] += gain * event[: stop - start]


def filtered(x: np.ndarray, low: float | None = None, high: float | None = None, order: int = 2) -> np.ndarray:
    """``x`` band-limited to [low, high] Hz by a Butterworth filter; a missing edge is left open."""
    nyquist = 0.97 * SAMPLE_RATE / 2
    high = None if high is None or high >= nyquist else high
    if low is None and high is None:
        return x
    if low is None:
        sos = signal.butter(order, high, "lowpass", fs=SAMPLE_RATE, output="sos")
    elif high is None:
        sos = signal.butter(order, low, "highpass", fs=SAMPLE_RATE, output="sos")
    else:
        sos = signal.butter(order, [low, high], "bandpass", fs=SAMPLE_RATE, output="sos")
    return signal.sosfilt(sos, x)


def envelope(seconds: float, attack: float, release: float) -> np.ndarray:
    """Trapezoid gain: linear rise over ``attack`` s, flat, then fall over the last ``release`` s."""
    t = times(seconds)
    return np.clip(np.minimum(t / max(attack, 1e-4), (t[-1] - t) / max(release, 1e-4)), 0.0, 1.0)


def gain_db(rng: Rng, low: float, high: float) -> float:
    """A random linear gain between ``low`` and ``high`` dB."""
    return float(10 ** (rng.uniform(low, high) / 20))


def log_uniform(rng: Rng, low: float, high: float) -> float:
    """A value spread evenly in log scale between ``low`` and ``high`` (for frequencies)."""
    return float(np.exp(rng.uniform(np.log(low), np.log(high))))


def wander(rng: Rng, seconds: float, changes_per_second: float, low: float, high: float) -> np.ndarray:
    """A slowly varying random curve in [low, high], one value per sample."""
    knots = np.arange(0, seconds + 2 / changes_per_second, 1 / changes_per_second)
    return np.interp(times(seconds), knots, rng.uniform(low, high, knots.size))


def noise_burst(rng: Rng, seconds: float, low: float | None, high: float | None, attack: float,
                decay: float) -> np.ndarray:
    """Band-limited noise with a quick rise and exponential decay (thuds, clicks, splashes)."""
    t = times(seconds)
    shape = np.minimum(1.0, t / attack) * np.exp(-t / decay)
    return filtered(rng.standard_normal(t.size), low, high) * shape


def ringing(freqs: ArrayLike, decays: ArrayLike, amps: ArrayLike, seconds: float) -> np.ndarray:
    """Decaying sinusoidal modes: the sound of a struck body (wood, metal, glass)."""
    t = times(seconds)
    freqs, decays, amps = (np.atleast_1d(np.asarray(v, dtype=float))[:, None] for v in (freqs, decays, amps))
    onset = np.minimum(1.0, t / 0.0005)
    return onset * (amps * np.exp(-t / decays) * np.sin(2 * np.pi * freqs * t)).sum(axis=0)


def struck(rng: Rng, base_hz: float, ratios: ArrayLike, decay: float, seconds: float) -> np.ndarray:
    """A struck object: modes at ``base_hz`` times ``ratios`` (each detuned a little), random weights."""
    ratios = np.asarray(ratios) * rng.uniform(0.97, 1.03, len(ratios))
    amps = rng.uniform(0.3, 1.0, len(ratios)) / np.arange(1, len(ratios) + 1)
    return ringing(base_hz * ratios, decay * rng.uniform(0.6, 1.2, len(ratios)) / np.sqrt(ratios), amps, seconds)


def glide_phase(f_start: float, f_end: float, seconds: float) -> np.ndarray:
    """Phase (rad) of a tone whose frequency glides geometrically from ``f_start`` to ``f_end``."""
    return 2 * np.pi * np.cumsum(np.geomspace(f_start, f_end, samples(seconds))) / SAMPLE_RATE


def harmonic_tone(f0: float, seconds: float, harmonics: int, decay: float) -> np.ndarray:
    """A plucked or struck pitched note: ``harmonics`` partials falling off as 1/k."""
    k = np.arange(1, harmonics + 1)
    return ringing(f0 * k, decay / np.sqrt(k), 1.0 / k, seconds)


def shaped_noise(rng: Rng, seconds: float, centre_hz: ArrayLike, octaves: float) -> np.ndarray:
    """Noise whose spectrum is a log-frequency bump at ``centre_hz`` (a scalar, or a curve of any
    length spread over the clip) ``octaves`` wide: streams, rushes, hums of air."""
    n = samples(seconds)
    freqs, _, spectrum = signal.stft(rng.standard_normal(n), fs=SAMPLE_RATE, nperseg=512)
    centre = np.atleast_1d(np.asarray(centre_hz, dtype=float))
    centre = np.interp(np.linspace(0, 1, spectrum.shape[1]), np.linspace(0, 1, centre.size), centre)
    distance = np.log2(np.maximum(freqs, 10.0)[:, None] / centre[None, :]) / octaves
    _, x = signal.istft(spectrum * np.exp(-0.5 * distance**2), fs=SAMPLE_RATE, nperseg=512)
    return x[:n] if x.size >= n else np.pad(x, (0, n - x.size))


def clicks(rng: Rng, seconds: float, rate: ArrayLike, low: float | None, high: float | None) -> np.ndarray:
    """Sparse random clicks at ``rate`` per second (scalar or per-sample curve), heavy-tailed in loudness:
    crackle, droplets, leaf grains."""
    n = samples(seconds)
    hits = rng.random(n) < np.broadcast_to(rate, (n,)) / SAMPLE_RATE
    impulses = np.zeros(n)
    impulses[hits] = (rng.pareto(3.0, hits.sum()) + 1) * rng.choice([-1.0, 1.0], hits.sum())
    return filtered(impulses, low, high)


def bubbles(rng: Rng, seconds: float, rate: float, low: float, high: float) -> np.ndarray:
    """Water bubbles: short sine chirps rising in pitch, sizes spread between ``low`` and ``high`` Hz."""
    track = silence(seconds)
    for at in np.sort(rng.uniform(0, seconds, rng.poisson(rate * seconds))):
        f0 = log_uniform(rng, low, high)
        length = rng.uniform(0.01, 0.04) * np.sqrt(1000 / f0)
        t = times(length)
        chirp = np.sin(glide_phase(f0, f0 * rng.uniform(1.2, 2.5), length)) * np.exp(-4 * t / length)
        place(track, chirp, at, gain_db(rng, -12, 0))
    return track


def stick_slip(rng: Rng, seconds: float, rate: tuple[float, float], jitter: float, body_hz: float,
               ring: float = 0.004) -> np.ndarray:
    """Friction (creaks, squeaks, scrapes): slip impulses whose rate glides over ``rate`` Hz, each
    ringing the surface at ``body_hz``. Small ``jitter`` gives a tonal creak, large a noisy scrape."""
    n = samples(seconds)
    cycles = np.cumsum(np.geomspace(rate[0], rate[1], n)) / SAMPLE_RATE
    slips = np.flatnonzero(np.diff(np.floor(cycles), prepend=0.0) > 0).astype(float)
    slips += rng.normal(0, jitter * SAMPLE_RATE / np.mean(rate), slips.size)
    slips = np.clip(slips, 0, n - 1).astype(int)
    impulses = np.zeros(n)
    np.add.at(impulses, slips, rng.lognormal(0, 0.2 + jitter, slips.size))
    body = struck(rng, body_hz, (1.0, 1.7, 2.9, 4.3), ring, 8 * ring)
    out = signal.fftconvolve(impulses, body)[:n]
    return out * envelope(seconds, min(0.05, seconds / 4), min(0.08, seconds / 3))


def bouts(rng: Rng, seconds: float, active: tuple[float, float],
          pause: tuple[float, float]) -> Iterator[tuple[float, float]]:
    """Start and length (s) of bouts of activity separated by pauses, filling the clip."""
    at = rng.uniform(0, pause[1])
    while at < seconds - 0.2:
        length = min(rng.uniform(*active), seconds - at)
        yield at, length
        at += length + rng.uniform(*pause)


def room_tone(rng: Rng, seconds: float) -> np.ndarray:
    """The quiet background of a recording: soft pinkish noise whose level drifts (same for all categories)."""
    return shaped_noise(rng, seconds, 400.0, 2.5) * wander(rng, seconds, 0.2, 0.5, 1.5)


def unit(x: np.ndarray) -> np.ndarray:
    """``x`` scaled to unit RMS (left as is when silent), so layers can be mixed by relative level."""
    level = float(np.sqrt(np.mean(x**2)))
    return x / level if level > 1e-12 else x


def normalised(x: np.ndarray, rms: float = 0.1, peak: float = 0.9) -> np.ndarray:
    """``x`` scaled to ``rms``, or less where that would push a sample past ``peak``."""
    level = float(np.sqrt(np.mean(x**2)))
    top = float(np.max(np.abs(x)))
    return x * min(rms / level, peak / top) if top > 0 else x


def mix(*layers: np.ndarray) -> np.ndarray:
    """Sum of events of different lengths, all starting together (shorter ones padded with silence)."""
    out = np.zeros(max(layer.size for layer in layers))
    for layer in layers:
        out[: layer.size] += layer
    return out


def near(rng: Rng, value: float, spread: float = 0.15) -> float:
    """``value`` varied by up to ``spread`` (a fraction) either way: one event of a familiar object."""
    return float(value * rng.uniform(1 - spread, 1 + spread))
