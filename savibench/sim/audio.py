"""What the agent hears at each step: received binaural windows and their spectrograms.

One env step is one second of audio. At step ``i`` a sound source plays window ``w`` of its mono
16 kHz clip (``w = (offset + i) mod n_windows``, chosen by the caller); the agent receives that
window convolved with the *current* binaural room impulse response (RIR), keeping only the window's
own samples ('valid' convolution, as the official SoundSpaces code does). The convolution needs the
``L - 1`` samples before the window; they are taken cyclically from the clip (from its end when
the window is near the start), which models a sound that has been playing for a while, so the
reverberation of earlier samples through the current RIR enters the window.

The spectrogram follows the official recipe exactly: per ear a centred STFT (n_fft 512, hop 160,
400-sample periodic Hann zero-padded to 512, zero padding at the edges as librosa >= 0.10) gives
a 257x101 magnitude, which is mean-pooled in 4x4 blocks the way scikit-image's ``block_reduce``
does (zero-padded to 260x104, every block divided by 16), then ``log1p``; the ears are stacked
last with the left ear in channel 0, giving (65, 26, 2). It is computed in float32 and matches
librosa + scikit-image to a relative 1e-4.

:class:`AudioRenderer` is the batched, cached form an environment holds: clips are registered once,
RIRs come from a callable, and FFTs of RIRs and of clip segments are kept in LRU caches.

The FFTs run through ``torch.fft`` (Intel MKL in the CPU wheels), faster than ``scipy.fft``'s
pocketfft on batches of envs, on ``workers`` threads (default 1). Its results depend neither on the
thread count, nor on the arrays' alignment, nor on the batch an item is in, so a source gives the
same spectrogram whatever the other envs hear. On some CPUs (seen on an AMD EPYC) MKL transforms a
lone row by another code path than a batch of rows (6e-5 apart on a 32768-point rfft), so a lone row
is transformed as a batch of two (:func:`_by_rows`). MKL sets every call up afresh, which costs a batch
of one env more than pocketfft would (``savibench bench env`` shows both).

RIRs are used whole. Ending them where their remaining energy falls below a threshold would shrink
the FFTs, but windows that hold mostly the reverberation of earlier sound then move by more than
the 1e-4 (log1p) the recipe allows unless the threshold is so low that 1-s RIRs stay nearly whole
(``test_renderer_equals_the_recipe_on_rirs_of_a_real_home`` fails at -60 dB and at -90 dB).
"""

from __future__ import annotations

import contextlib
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.signal

from savibench.errors import SavibenchError, unknown

SAMPLE_RATE = 16000
WINDOW_SAMPLES = SAMPLE_RATE  # one env step = one second of audio
N_FFT = 512
HOP_LENGTH = 160
WIN_LENGTH = 400
POOL = 4
SPECTROGRAM_SHAPE = (65, 26, 2)

_N_FRAMES = 1 + WINDOW_SAMPLES // HOP_LENGTH  # 101 with centred frames
_N_BINS = N_FFT // 2 + 1  # 257
_TIME_BLOCKS = -(-_N_FRAMES // POOL)  # 26
_FREQUENCY_BLOCKS = -(-_N_BINS // POOL)  # 65
_CHUNK_EARS = 8  # ears transformed at a time (4.7 MB of buffers): fastest of 2, 4, 8 and 16 here
_ITEMS_CONVOLVED = 8  # items convolved at a time (2 MB of spectra at FFT size 32768): they stay in cache
# RIR spectra cached per env of a batch: room for the four headings of an agent's node and of the
# two nodes before it, to which an agent turning in place or stepping back returns.
RIR_SPECTRA_PER_ENV = 12
# Frames are taken over the Hann's 400 non-zero samples only: that is a circular shift of
# librosa's 512-sample frame, which leaves the FFT magnitude unchanged.
_EDGE_PAD = N_FFT // 2 - (N_FFT - WIN_LENGTH) // 2
_HANN = scipy.signal.get_window("hann", WIN_LENGTH, fftbins=True).astype(np.float32)


@contextlib.contextmanager
def _fft_threads(workers: int) -> Iterator[object]:
    """``torch`` with its intra-op threads set to ``workers`` for the FFTs inside, then restored."""
    import torch

    if workers < 1:
        raise SavibenchError(f"workers={workers}: the FFTs need at least 1 thread.")
    previous = torch.get_num_threads()
    if previous != workers:
        torch.set_num_threads(workers)
    try:
        yield torch
    finally:
        if previous != workers:
            torch.set_num_threads(previous)


def _by_rows(array: np.ndarray, transform: Callable, workers: int) -> np.ndarray:
    """``transform`` (a ``torch.fft`` function of a tensor) along the last axis of ``array`` on ``workers``
    threads; a lone row is transformed doubled, so that MKL takes its batched path, as for every other item."""
    lone = array.size == array.shape[-1]
    rows = np.broadcast_to(array.reshape(1, -1), (2, array.shape[-1])).copy() if lone else array
    with _fft_threads(workers) as torch:
        result = transform(torch.from_numpy(rows)).numpy()
    return result[:1].reshape(*array.shape[:-1], -1) if lone else result


def _rfft(signal: np.ndarray, workers: int) -> np.ndarray:
    """Real FFT along the last axis of a writable float32 array: complex64."""
    import torch

    return _by_rows(signal, lambda rows: torch.fft.rfft(rows, dim=-1), workers)


def _irfft(spectrum: np.ndarray, size: int, workers: int) -> np.ndarray:
    """Inverse of :func:`_rfft` for signals of ``size`` samples: float32."""
    import torch

    return _by_rows(spectrum, lambda rows: torch.fft.irfft(rows, n=size, dim=-1), workers)


def spectrogram(audio: np.ndarray, workers: int = 1) -> np.ndarray:
    """Binaural 1-s windows ``(..., 2, 16000)`` -> log-magnitude spectrograms ``(..., 65, 26, 2)``.

    Any leading batch dimensions are kept; the result is float32, left ear in channel 0.
    ``workers`` is the number of threads of the FFTs.
    """
    audio = np.asarray(audio, dtype=np.float32)
    if audio.shape[-2:] != (2, WINDOW_SAMPLES):
        raise SavibenchError(
            f"audio has shape {audio.shape}; expected (..., 2, {WINDOW_SAMPLES}) binaural 1-s windows "
            f"at {SAMPLE_RATE} Hz (left ear first)."
        )
    ears = audio.reshape(-1, WINDOW_SAMPLES)
    pooled = np.empty((ears.shape[0], _TIME_BLOCKS, _FREQUENCY_BLOCKS), dtype=np.float32)
    # A few ears at a time keep the working buffers in cache; they are reused across chunks
    # because only their non-zero parts are overwritten.
    padded = np.zeros((_CHUNK_EARS, _EDGE_PAD + WINDOW_SAMPLES + _EDGE_PAD), dtype=np.float32)
    windowed = np.zeros((_CHUNK_EARS, _N_FRAMES, N_FFT), dtype=np.float32)
    # Zero-padded to whole 4x4 blocks, as block_reduce pads.
    magnitude = np.zeros((_CHUNK_EARS, _TIME_BLOCKS * POOL, _FREQUENCY_BLOCKS * POOL), dtype=np.float32)
    with _fft_threads(workers) as torch:
        hann, frames = torch.from_numpy(_HANN), torch.from_numpy(padded).unfold(-1, WIN_LENGTH, HOP_LENGTH)
        # Windowed frames in a zero-filled n_fft buffer: faster than rfft's own zero padding.
        windowed_frames = torch.from_numpy(windowed)
        for first in range(0, ears.shape[0], _CHUNK_EARS):
            chunk = ears[first : first + _CHUNK_EARS]
            count = chunk.shape[0]
            padded[:count, _EDGE_PAD:-_EDGE_PAD] = chunk
            torch.mul(frames[:count], hann, out=windowed_frames[:count, :, :WIN_LENGTH])  # faster than numpy's
            spectrum = torch.fft.rfft(windowed_frames[:count], dim=-1).numpy()
            np.abs(spectrum, out=magnitude[:count, :_N_FRAMES, :_N_BINS])
            pooled[first : first + count] = _block_means(magnitude[:count])
        torch.log1p(torch.from_numpy(pooled), out=torch.from_numpy(pooled))  # as exact as numpy's, 8x faster
    log_pooled = pooled.reshape(audio.shape[:-1] + pooled.shape[1:])  # (..., ear, time, freq)
    return np.ascontiguousarray(np.swapaxes(log_pooled, -1, -3))


def _block_means(magnitude: np.ndarray) -> np.ndarray:
    """Means of the 4x4 blocks of zero-padded magnitudes (ears, 104, 260) -> (ears, 26, 65)."""
    time_sums = magnitude.reshape(magnitude.shape[0], _TIME_BLOCKS, POOL, -1).sum(axis=-2)
    # Strided slices add up a block's four bins faster than a reduction over a length-4 axis.
    block_sums = time_sums[..., 0::POOL] + time_sums[..., 1::POOL]
    for offset in range(2, POOL):
        block_sums += time_sums[..., offset::POOL]
    return block_sums * np.float32(1.0 / POOL**2)


def fft_size(rir_length: int) -> int:
    """The FFT size used to convolve one 1-s window with an RIR of ``rir_length`` samples.

    The power of two at least ``WINDOW_SAMPLES + rir_length - 1`` (so circular convolution leaves the
    window's samples unaliased): fast sizes for MKL, and one size (32768) for every RIR of 770 to
    16769 samples, which then share one batch and one set of cached clip-segment FFTs.
    """
    return 1 << (WINDOW_SAMPLES + rir_length - 2).bit_length()


def clip_segment(clip: np.ndarray, window_index: int, length: int) -> np.ndarray:
    """The ``length`` samples of ``clip`` that end with window ``window_index``, read cyclically."""
    stop = (window_index % (clip.shape[0] // WINDOW_SAMPLES) + 1) * WINDOW_SAMPLES
    start = stop - length
    if start >= 0:
        return clip[start:stop]
    return np.take(clip, np.arange(start, stop), mode="wrap")


def received_window(clip: np.ndarray, window_index: int, rir: np.ndarray) -> np.ndarray:
    """Window ``window_index`` of a mono clip as heard through a binaural ``rir`` (2, L): (2, 16000).

    Equals ``scipy.signal.fftconvolve(history, rir[ear], 'valid')`` per ear, where ``history`` is
    the L - 1 samples before the window (cyclic in the clip) followed by the window.
    """
    return received_windows([clip], [window_index], [rir])[0]


def received_windows(
    clips: Sequence[np.ndarray],
    window_indices: Sequence[int],
    rirs: Sequence[np.ndarray],
    workers: int = 1,
) -> np.ndarray:
    """Batched :func:`received_window`: one (clip, window, RIR) per item -> ``(B, 2, 16000)``."""
    if not len(clips) == len(window_indices) == len(rirs):
        raise SavibenchError(
            f"got {len(clips)} clips, {len(window_indices)} window indices and {len(rirs)} RIRs; "
            "pass one of each per batch item."
        )
    clips = [_checked_clip("clip", clip) for clip in clips]
    rirs = [_checked_rir("rir", rir) for rir in rirs]
    received = np.zeros((len(clips), 2, WINDOW_SAMPLES), dtype=np.float32)
    sizes = np.array([fft_size(rir.shape[1]) for rir in rirs])
    for size in np.unique(sizes):
        items = np.flatnonzero(sizes == size)
        segments = np.stack([clip_segment(clips[i], window_indices[i], size) for i in items])
        segment_spectra = _rfft(segments, workers)
        rir_spectra = _rir_spectra([rirs[i] for i in items], size, workers)
        received[items] = _convolve(segment_spectra, rir_spectra, size, workers)
    return received


def _rir_spectra(rirs: Sequence[np.ndarray], size: int, workers: int) -> np.ndarray:
    """FFTs of size ``size`` of binaural RIRs of possibly different lengths: (n, 2, size // 2 + 1)."""
    return _rfft(_RirPadding().fill(rirs, size), workers)


class _RirPadding:
    """Binaural RIRs zero-padded to an FFT size in a buffer kept for the next batch, so that only
    what an earlier RIR left beyond a shorter one's end has to be zeroed again."""

    def __init__(self) -> None:
        self._buffer = np.zeros((0, 2, 0), dtype=np.float32)
        self._lengths = np.zeros(0, dtype=int)  # samples written into each row

    def fill(self, rirs: Sequence[np.ndarray], size: int) -> np.ndarray:
        """The RIRs, zero-padded to ``size`` samples: (n, 2, size), valid until the next call."""
        if self._buffer.shape[2] != size or self._buffer.shape[0] < len(rirs):
            self._buffer = np.zeros((len(rirs), 2, size), dtype=np.float32)
            self._lengths = np.zeros(len(rirs), dtype=int)
        for row, rir in enumerate(rirs):
            length = rir.shape[1]
            self._buffer[row, :, :length] = rir
            self._buffer[row, :, length : self._lengths[row]] = 0.0
            self._lengths[row] = length
        return self._buffer[: len(rirs)]


def _convolve(
    segment_spectra: Sequence[np.ndarray], rir_spectra: Sequence[np.ndarray], size: int, workers: int
) -> np.ndarray:
    """Each segment through its binaural RIR, keeping the last window's samples: (n, 2, 16000).

    A few items at a time, so that their products stay in cache for the inverse FFT.
    """
    received = np.empty((len(rir_spectra), 2, WINDOW_SAMPLES), dtype=np.float32)
    chunk = _ITEMS_CONVOLVED
    product = np.empty((min(len(rir_spectra), chunk), 2, size // 2 + 1), dtype=np.complex64)
    for first in range(0, len(rir_spectra), chunk):
        count = min(chunk, len(rir_spectra) - first)
        items = zip(product[:count], segment_spectra[first : first + count], rir_spectra[first : first + count],
                    strict=True)
        for row, segment_spectrum, rir_spectrum in items:
            np.multiply(segment_spectrum, rir_spectrum, out=row)  # one segment FFT serves both ears
        received[first : first + count] = _irfft(product[:count], size, workers)[..., size - WINDOW_SAMPLES :]
    return received


def _checked_clip(name: str, clip: np.ndarray) -> np.ndarray:
    clip = np.asarray(clip, dtype=np.float32)
    if clip.ndim != 1 or clip.shape[0] == 0 or clip.shape[0] % WINDOW_SAMPLES:
        raise SavibenchError(
            f"{name} has shape {clip.shape}; expected a mono 1-D array of whole seconds at "
            f"{SAMPLE_RATE} Hz (a positive multiple of {WINDOW_SAMPLES} samples): trim or pad it."
        )
    if not np.all(np.isfinite(clip)):
        raise SavibenchError(f"{name} contains NaN or infinite samples; fix the sound file.")
    return clip


def _checked_rir(name: str, rir: np.ndarray) -> np.ndarray:
    rir = np.asarray(rir, dtype=np.float32)
    if rir.ndim != 2 or rir.shape[0] != 2 or rir.shape[1] == 0:
        raise SavibenchError(
            f"{name} has shape {rir.shape}; expected a binaural impulse response (2, L) with L >= 1, "
            "left ear first."
        )
    if not np.all(np.isfinite(rir)):
        raise SavibenchError(f"{name} contains NaN or infinite samples; check the acoustics model.")
    return rir


@dataclass(frozen=True, slots=True)
class SoundSource:
    """One sounding source at one step: which clip, which of its windows, and through which RIR."""

    clip_id: str
    window_index: int
    rir_key: Hashable


class _LRU:
    """A least-recently-used map of spectra holding at most ``capacity`` items (0 keeps nothing).

    Arrays it returns are its own storage: read them before the next :meth:`update`.
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 0:
            raise SavibenchError(f"cache size {capacity} is negative; pass 0 to disable caching.")
        self.capacity = capacity
        self.hits = 0
        self.misses = 0
        self._items: OrderedDict[Hashable, np.ndarray] = OrderedDict()

    def get(self, key: Hashable) -> np.ndarray | None:
        value = self._items.get(key)
        if value is None:
            self.misses += 1
            return None
        self.hits += 1
        self._items.move_to_end(key)
        return value

    def update(self, new_items: dict[Hashable, np.ndarray]) -> None:
        """Keep copies of new items, evicting the least recently used ones when full.

        Copies, so that a row of a batch does not keep the whole batch alive. A copy goes into the
        memory of the item it evicts when their shapes agree: in the steady state of an env, with
        a new RIR at every step, this saves an allocation, page faults and a free per item.
        """
        if self.capacity == 0:
            return
        for key, value in new_items.items():
            storage = None
            if len(self._items) >= self.capacity:
                _, evicted = self._items.popitem(last=False)
                storage = evicted if evicted.shape == value.shape else None
            if storage is None:
                storage = np.empty_like(value)
            np.copyto(storage, value)
            self._items[key] = storage

    def __len__(self) -> int:
        return len(self._items)


class AudioRenderer:
    """Batched received audio and spectrograms for many envs, with FFT caches.

    Clips are registered once with :meth:`add_clip`. ``rir_for(key)`` returns the binaural RIR
    (2, L) for a cache key (e.g. scene, source, receiver node, heading), and ``rirs_for(keys)``, when
    given, those of a list of keys at once (the RIRs a batch misses are then asked for in one call,
    which lets the acoustics render them together); the renderer keeps the
    FFTs of the last ``rir_cache_size`` RIRs (plus ``RIR_SPECTRA_PER_ENV`` per env of the batch
    announced with :meth:`make_room_for`) and of the last ``segment_cache_size`` clip segments. At
    FFT size 32768 (a 1-s RIR) an RIR spectrum takes 262 kB and a segment spectrum 131 kB, so the
    default sizes hold up to about 134 MB, plus 3.1 MB per announced env, and a buffer of 262 kB per
    RIR fetched in one batch is kept for the next. Not thread-safe: use one renderer per thread.

    Example::

        renderer = AudioRenderer(rir_for=acoustics.rir)
        renderer.add_clip("toilet/train", clip)
        batch = [[SoundSource("toilet/train", 3, key)], []]  # env 0 hears one source, env 1 silence
        spectrograms = renderer.render(batch)  # (2, 65, 26, 2)
    """

    def __init__(
        self,
        rir_for: Callable[[Hashable], np.ndarray],
        rir_cache_size: int = 256,
        segment_cache_size: int = 512,
        workers: int = 1,
        rirs_for: Callable[[list[Hashable]], Sequence[np.ndarray]] | None = None,
    ) -> None:
        self._rir_for = rir_for
        self._rirs_for = rirs_for
        self._rir_cache_size = rir_cache_size
        self._rir_spectra = _LRU(rir_cache_size)
        self._rir_padding = _RirPadding()
        self._segment_spectra = _LRU(segment_cache_size)
        self._clips: dict[str, np.ndarray] = {}
        self.workers = workers

    def make_room_for(self, envs: int) -> None:
        """Let the RIR-spectrum cache hold ``RIR_SPECTRA_PER_ENV`` more spectra per env for a batch
        of ``envs`` envs; the largest batch announced sets the room (several batches sharing the
        renderer get less per env, and one that is gone gives none back)."""
        if envs < 0:
            raise SavibenchError(f"make_room_for({envs}): the number of envs cannot be negative.")
        self._rir_spectra.capacity = max(self._rir_spectra.capacity, self._rir_cache_size + RIR_SPECTRA_PER_ENV * envs)

    def add_clip(self, clip_id: str, clip: np.ndarray) -> None:
        """Register a mono 16 kHz clip of whole seconds; re-adding identical samples is a no-op."""
        clip = _checked_clip(f"clip {clip_id!r}", clip)
        known = self._clips.get(clip_id)
        if known is not None and not np.array_equal(known, clip):
            raise SavibenchError(
                f"clip {clip_id!r} is already registered with different samples; use a new clip id."
            )
        clip.setflags(write=False)
        self._clips[clip_id] = clip

    def has_clip(self, clip_id: str) -> bool:
        """Whether a clip is registered under ``clip_id``."""
        return clip_id in self._clips

    def n_windows(self, clip_id: str) -> int:
        """How many 1-s windows the registered clip has."""
        return self._clip(clip_id).shape[0] // WINDOW_SAMPLES

    def cache_stats(self) -> dict[str, int]:
        """Hits, misses and sizes of the RIR-spectrum and clip-segment caches since construction."""
        return {
            "rir_hits": self._rir_spectra.hits,
            "rir_misses": self._rir_spectra.misses,
            "rir_cached": len(self._rir_spectra),
            "segment_hits": self._segment_spectra.hits,
            "segment_misses": self._segment_spectra.misses,
            "segment_cached": len(self._segment_spectra),
        }

    def render(self, batch: Sequence[Sequence[SoundSource]]) -> np.ndarray:
        """Spectrograms ``(B, 65, 26, 2)`` of what each env hears (the sum of its sources)."""
        return spectrogram(self.received(batch), workers=self.workers)

    def received(self, batch: Sequence[Sequence[SoundSource]]) -> np.ndarray:
        """Binaural waveforms ``(B, 2, 16000)``: per env, the sum of its sources' received windows.

        An env with no source (silence, e.g. after the sound's duration) receives zeros.
        """
        sources = [source for env_sources in batch for source in env_sources]
        counts = np.array([len(env_sources) for env_sources in batch], dtype=int)
        envs = np.repeat(np.arange(len(batch)), counts)
        # Each source's rank within its env: sources of equal rank belong to distinct envs, so
        # they can be added with plain fancy indexing (np.add.at is several times slower).
        ranks = np.arange(len(sources)) - np.repeat(np.cumsum(counts) - counts, counts)
        if not sources:
            return np.zeros((len(batch), 2, WINDOW_SAMPLES), dtype=np.float32)
        new_rir_spectra: dict[Hashable, np.ndarray] = {}
        new_segment_spectra: dict[Hashable, np.ndarray] = {}
        rir_spectra = self._rir_spectra_for([source.rir_key for source in sources], new_rir_spectra)
        sizes = np.array([2 * (spectrum.shape[-1] - 1) for spectrum in rir_spectra])
        convolved = []
        for size in np.unique(sizes):
            items = np.flatnonzero(sizes == size)
            segments = self._segment_spectra_for([sources[i] for i in items], int(size), new_segment_spectra)
            waves = _convolve(segments, [rir_spectra[i] for i in items], size, self.workers)
            convolved.append((items, waves))
        # Cached only now: a new entry may reuse the memory of one that this batch was reading.
        self._rir_spectra.update(new_rir_spectra)
        self._segment_spectra.update(new_segment_spectra)
        if len(convolved) == 1 and np.all(counts == 1):
            return convolved[0][1]  # the common case, one source per env: nothing to add up
        received = np.zeros((len(batch), 2, WINDOW_SAMPLES), dtype=np.float32)
        for items, waves in convolved:
            for rank in np.unique(ranks[items]):
                chosen = ranks[items] == rank
                received[envs[items][chosen]] += waves[chosen]
        return received

    def _clip(self, clip_id: str) -> np.ndarray:
        clip = self._clips.get(clip_id)
        if clip is None:
            raise unknown("clip", clip_id, sorted(self._clips))
        return clip

    def _rir_spectra_for(self, keys: Sequence[Hashable], new: dict[Hashable, np.ndarray]) -> list[np.ndarray]:
        """RIR spectra for ``keys``, computing the missing ones batched by FFT size into ``new``."""
        found = {key: self._rir_spectra.get(key) for key in dict.fromkeys(keys)}
        missing = [key for key, spectrum in found.items() if spectrum is None]
        computed = self._rirs_for(missing) if self._rirs_for else [self._rir_for(key) for key in missing]
        rirs = {key: _checked_rir(f"rir_for({key!r})", rir) for key, rir in zip(missing, computed, strict=True)}
        sizes = {key: fft_size(rir.shape[1]) for key, rir in rirs.items()}
        for size in set(sizes.values()):
            group = [key for key in missing if sizes[key] == size]
            spectra = _rfft(self._rir_padding.fill([rirs[key] for key in group], size), self.workers)
            for key, spectrum in zip(group, spectra, strict=True):
                found[key] = new[key] = spectrum
        return [found[key] for key in keys]

    def _segment_spectra_for(
        self, sources: Sequence[SoundSource], size: int, new: dict[Hashable, np.ndarray]
    ) -> list[np.ndarray]:
        """FFTs of size ``size`` of the clip segments ending with each source's window; the
        missing ones are computed in one batch into ``new``."""
        keys = [(s.clip_id, s.window_index % self.n_windows(s.clip_id), size) for s in sources]
        found = {key: self._segment_spectra.get(key) for key in dict.fromkeys(keys)}
        missing = [key for key, spectrum in found.items() if spectrum is None]
        if missing:
            segments = np.stack([clip_segment(self._clip(clip), window, size) for clip, window, _ in missing])
            spectra = _rfft(segments, self.workers)
            for key, spectrum in zip(missing, spectra, strict=True):
                found[key] = new[key] = spectrum
        return [found[key] for key in keys]
