"""The listener's head as binaural filters: a rigid sphere with Brown & Duda's structural pinna.

Brown & Duda, "A structural model for binaural sound synthesis", IEEE Trans. Speech Audio Process.
6(5), 1998, built from three parts, each applied per arrival in the frequency domain:

* **Interaural time difference**: Woodworth's formula on the lateral angle, (a / c)(theta + sin theta),
  which mirrors sources behind the ears onto the front (the cone of confusion).
* **Head shadow**: their one-pole/one-zero filter per ear, H = (1 + j alpha w / 2 w0) / (1 + j w / 2 w0),
  with alpha from the angle between the arrival and the ear's axis. Left/right symmetric and front/back
  symmetric: it gives the ILD, never the front/back cue.
* **Pinna**: their five pinna echoes, arriving tau_k = A_k cos(theta / 2) sin(D_k (90 deg - phi)) + B_k
  samples at 44.1 kHz after the sound itself with reflection coefficients rho_k (their Table I), theta the
  azimuth (0 ahead, +-180 deg behind) and phi the elevation. cos(theta / 2) falls from 1 ahead to 0 behind,
  so the echoes move, and with them the comb of notches and peaks above 2 kHz: the front/back cue. Both
  ears get the same pinna (cos(theta / 2) is even in theta), so ITD and ILD are untouched. The paper
  fitted the frontal hemisphere; here the formula is used as written over the whole sphere (our choice).
  The coefficients sum to 1, so the pinna leaves low frequencies alone. Only the
  :data:`PINNA_ARRIVALS` strongest arrivals of a response (the direct sound and the first reflections,
  which carry the direction) get the echoes: rendering them for every late image would cost six times
  as much for a filter that averages out over the diffuse field.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.fft
import threadpoolctl

from savibench.sim.types import HEADING_VECTORS

SAMPLE_RATE = 16000  # Hz, of every impulse response
SPEED_OF_SOUND = 343.0  # m/s
HEAD_RADIUS = 0.0875  # m
PINNA_ARRIVALS = 8  # strongest arrivals of a response that get the pinna echoes
_ALPHA_MIN, _THETA_MIN = 0.1, 150.0  # Brown & Duda head-shadow constants (theta in degrees)
# Brown & Duda (1998) Table I: reflection coefficient, A, B (samples at 44.1 kHz) and D of each pinna echo.
_PINNA_RHO = np.array([0.5, -1.0, 0.5, -0.25, 0.25])
_PINNA_A = np.array([1.0, 5.0, 5.0, 5.0, 5.0])
_PINNA_B = np.array([2.0, 4.0, 7.0, 11.0, 13.0])
_PINNA_D = np.array([1.0, 0.5, 0.5, 0.5, 0.5])
_PINNA_RATE = 44100.0  # Hz, the sample rate of the table's delays
_TAPER_HZ = (7000.0, 8000.0)  # raised-cosine roll-off to Nyquist, so fractional delays ring briefly
EARLY_MARGIN = 64  # samples of the early FFT grid kept free around the arrivals
_WIDTH_STEP = 32  # arrivals (and echoes) of a response are padded to a multiple of this


@dataclass(frozen=True)
class HeadAngles:
    """Where arrivals come from, seen by a head facing one heading (arrays over arrivals)."""

    lateral_sine: np.ndarray  # sine of the lateral angle, > 0 to the right
    azimuth: np.ndarray  # degrees, 0 ahead, +-180 behind
    elevation: np.ndarray  # degrees, > 0 above the ears

    @property
    def itd(self) -> np.ndarray:
        """Woodworth's interaural time difference in seconds, > 0 when the right ear leads."""
        return HEAD_RADIUS / SPEED_OF_SOUND * (np.arcsin(self.lateral_sine) + self.lateral_sine)

    def shadow_alpha(self, ear_axis: float) -> np.ndarray:
        """Brown & Duda's alpha for the ear on ``ear_axis`` (-1 left, +1 right)."""
        incidence = np.degrees(np.arccos(ear_axis * self.lateral_sine))
        return (1 + _ALPHA_MIN / 2) + (1 - _ALPHA_MIN / 2) * np.cos(np.pi * incidence / _THETA_MIN)

    def pinna_echoes(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 5) delays in seconds after each arrival and (5,) reflection coefficients of its pinna echoes."""
        front = np.cos(np.radians(self.azimuth) / 2)[:, None]  # 1 ahead, 0 behind
        spread = front * np.sin(np.radians(_PINNA_D * (90.0 - self.elevation[:, None])))
        return (_PINNA_A * spread + _PINNA_B) / _PINNA_RATE, _PINNA_RHO


def head_angles(directions: np.ndarray, heading: int | np.ndarray) -> HeadAngles:
    """Angles of unit ``directions`` (n, 3) from the head towards each arrival, for a head facing ``heading``
    (one for all, or one per direction)."""
    facing = HEADING_VECTORS[heading]
    right = facing[..., [1, 0, 2]] * np.array([1.0, -1.0, 0.0])
    lateral = np.clip((directions * right).sum(axis=-1), -1.0, 1.0)
    azimuth = np.degrees(np.arctan2(lateral, (directions * facing).sum(axis=-1)))
    elevation = np.degrees(np.arcsin(np.clip(directions[..., 2], -1.0, 1.0)))
    return HeadAngles(lateral, azimuth, elevation)


@dataclass(frozen=True)
class _FrequencyGrid:
    """An FFT grid of ``size`` samples: head-shadow terms and the factorisation of its bins.

    Bin k = high * low_steps + low, so exp(-j w_k tau) is the product of one phasor from a table over
    ``high`` and one over ``low``, and a sum over arrivals becomes a product of two small matrices.
    """

    size: int
    low_steps: int
    high_steps: int
    pole: np.ndarray  # (bins,) complex64: anti-ringing taper / (1 + j w / 2 w0)
    zero: np.ndarray  # (bins,) complex64: j w / 2 w0
    pole_zero: np.ndarray  # (bins,) complex64: their product


@functools.lru_cache(maxsize=8)
def _frequency_grid(size: int) -> _FrequencyGrid:
    bins = size // 2 + 1
    low_steps = int(np.ceil(np.sqrt(bins)))
    frequency = np.arange(bins) * SAMPLE_RATE / size
    taper = np.cos(np.pi / 2 * np.clip((frequency - _TAPER_HZ[0]) / (_TAPER_HZ[1] - _TAPER_HZ[0]), 0, 1)) ** 2
    corner = 2 * np.pi * frequency / (2 * SPEED_OF_SOUND / HEAD_RADIUS)
    pole, zero = (taper / (1 + 1j * corner)).astype(np.complex64), (1j * corner).astype(np.complex64)
    return _FrequencyGrid(size, low_steps, int(np.ceil(bins / low_steps)), pole, zero, pole * zero)


def _unit_phasors(turns: np.ndarray) -> np.ndarray:
    """exp(-2 pi j turns) as complex64, the turns (float64, overwritten) reduced to [0, 1) first."""
    turns -= np.floor(turns)  # exactly np.mod(turns, 1.0), several times faster
    phase = (-2 * np.pi * turns).astype(np.float32)
    phasors = np.empty(phase.shape, dtype=np.complex64)
    np.cos(phase, out=phasors.real)
    np.sin(phase, out=phasors.imag)
    return phasors


@functools.cache
def _blas_libraries() -> tuple:
    return tuple(threadpoolctl.ThreadpoolController().select(user_api="blas").lib_controllers)


@contextlib.contextmanager
def _single_threaded_blas() -> Iterator[None]:
    """BLAS on one thread inside: products this small only lose to thread contention.

    Sets the loaded BLAS libraries' thread counts directly (threadpoolctl's ``limit`` looks every
    library up afresh, which costs more than the products it guards).
    """
    previous = [library.num_threads for library in _blas_libraries()]
    for library, threads in zip(_blas_libraries(), previous, strict=True):
        if threads != 1:
            library.set_num_threads(1)
    try:
        yield
    finally:
        for library, threads in zip(_blas_libraries(), previous, strict=True):
            if threads != 1:
                library.set_num_threads(threads)


def _delay_sums(grid: _FrequencyGrid, delays: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """(r, w, bins) complex64 on ``grid``: per row of ``delays`` (r, n) in seconds, the ``w`` sums over its
    arrivals of exact fractional delays weighted by ``weights`` (r, w, n), one matrix product per row."""
    cycles = delays * (SAMPLE_RATE / grid.size)
    high = _unit_phasors(cycles[:, None, :] * (np.arange(grid.high_steps) * grid.low_steps)[:, None])  # (r, high, n)
    low = _unit_phasors(cycles[:, :, None] * np.arange(grid.low_steps))  # (r, n, low)
    weighted_high = (weights[:, :, None, :] * high[:, None]).reshape(len(delays), -1, delays.shape[1])
    with _single_threaded_blas():
        products = weighted_high @ low  # (r, w * high, low)
    return products.reshape(*weights.shape[:2], -1)[..., : len(grid.pole)]


def _ear_spectra(grid: _FrequencyGrid, delays: np.ndarray, amplitude: np.ndarray,
                 alpha: np.ndarray) -> np.ndarray:
    """Spectra (ears, bins) on ``grid``: in each row every arrival an exact fractional delay through the
    head shadow. ``delays``, ``amplitude`` and ``alpha`` are (ears, n).

    The shadow H = (1 + j alpha w / 2 w0) / (1 + j w / 2 w0) splits into a sum weighted by the
    amplitudes and one weighted by amplitude * alpha.
    """
    sums = _delay_sums(grid, delays, np.stack([amplitude, amplitude * alpha], axis=1).astype(np.float32))
    return grid.pole * (sums[:, 0] + grid.zero * sums[:, 1])


def _padded_width(width: int | np.ndarray) -> int | np.ndarray:
    """Arrivals per row rounded up to a whole number of :data:`_WIDTH_STEP`."""
    return -(-width // _WIDTH_STEP) * _WIDTH_STEP


_EARS = np.array([-1.0, 1.0])  # ear axes, left then right
_ITD_SHARE = np.array([0.5, -0.5])  # share of the ITD each ear's arrival is delayed by


@dataclass(frozen=True)
class _ArrivalTable:
    """Several responses' arrivals, each its own row of (k, width) arrays padded to a multiple of
    :data:`_WIDTH_STEP` (amplitude 0 in the padding):
    an item's arrivals first, then the pinna echoes of its :data:`PINNA_ARRIVALS` strongest, loudest first."""

    directions: np.ndarray  # (k, width, 3) unit vectors from the head
    delays: np.ndarray  # (k, width) s
    amplitude: np.ndarray  # (k, width)
    first_delay: np.ndarray  # (k,) s, the earliest arrival of each row
    widths: np.ndarray  # (k,) arrivals and echoes in each row

    @classmethod
    def of(cls, arrivals: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], headings: np.ndarray) -> _ArrivalTable:
        counts = np.array([len(item[1]) for item in arrivals])
        owner = np.repeat(np.arange(len(arrivals)), counts)
        directions, delays, amplitude = (np.concatenate(column) for column in zip(*arrivals, strict=True))
        starts = np.cumsum(counts) - counts
        by_loudness = np.lexsort((-np.abs(amplitude), owner))  # per item, loudest first; ties in order
        rank = np.arange(len(owner)) - starts[owner[by_loudness]]
        strongest, rank = by_loudness[rank < PINNA_ARRIVALS], rank[rank < PINNA_ARRIVALS]
        echo_delays, rho = head_angles(directions[strongest], headings[owner[strongest]]).pinna_echoes()
        echo_owner = np.repeat(owner[strongest], len(rho))
        rows = np.concatenate([owner, echo_owner])
        echo_columns = (counts[owner[strongest]] + len(rho) * rank)[:, None] + np.arange(len(rho))
        columns = np.concatenate([np.arange(len(owner)) - starts[owner], echo_columns.ravel()])
        widths = counts + len(rho) * np.minimum(counts, PINNA_ARRIVALS)
        padded = _padded_width(widths.max())
        table = cls(np.zeros((len(arrivals), padded, 3)), np.zeros((len(arrivals), padded)),
                    np.zeros((len(arrivals), padded)), np.minimum.reduceat(delays, starts), widths)
        echo_directions = np.repeat(directions[strongest], len(rho), axis=0)
        table.directions[rows, columns] = np.concatenate([directions, echo_directions])
        table.delays[rows, columns] = np.concatenate([delays, (delays[strongest, None] + echo_delays).ravel()])
        table.amplitude[rows, columns] = np.concatenate([amplitude, (amplitude[strongest, None] * rho).ravel()])
        return table


def early_responses(arrivals: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]], headings: Sequence[int],
                    length: int) -> np.ndarray:
    """(k, 2, length) float32 binaural sums of discrete arrivals, left ear first: one per item of ``arrivals``,
    at a head facing that item's heading.

    An item is (directions, delays, amplitude): unit vectors (n, 3) from the head towards each arrival, delays
    (n,) in seconds below ``length / SAMPLE_RATE`` (less the echoes' 0.4 ms) and pressures (n,). Each arrival
    gets its ITD, head shadow per ear and, for the strongest of its item, the pinna echoes, on the shortest
    FFT grid holding the item; items on one grid are rendered together, a few of similar length at a time.
    """
    responses = np.zeros((len(arrivals), 2, length), dtype=np.float32)
    heard = np.flatnonzero([len(item[1]) > 0 for item in arrivals])
    if len(heard) == 0:
        return responses
    table = _ArrivalTable.of([arrivals[i] for i in heard], np.asarray(headings)[heard])
    angles = head_angles(table.directions, np.asarray(headings)[heard, None])
    starts = np.maximum((table.first_delay * SAMPLE_RATE).astype(int) - EARLY_MARGIN, 0)
    spans = table.delays.max(axis=1) * SAMPLE_RATE - starts + 2 * EARLY_MARGIN
    sizes = np.minimum(np.left_shift(1, np.ceil(np.log2(np.maximum(spans, 1024))).astype(int)), length)
    starts = np.minimum(starts, length - sizes)
    alpha = angles.shadow_alpha(_EARS[:, None, None]).transpose(1, 0, 2)  # (k, ear, width)
    # Items are padded to a whole number of width steps, each its own: how BLAS splits a product's sums
    # depends on their length, and a response must not depend on which others it is rendered with.
    widths = _padded_width(table.widths)
    for size, width in sorted({*zip(sizes.tolist(), widths.tolist(), strict=True)}):
        rows = np.flatnonzero((sizes == size) & (widths == width))
        _render_on_grid(responses, heard[rows], table, rows, angles.itd, alpha, starts, size, width)
    return responses


def _render_on_grid(responses: np.ndarray, items: np.ndarray, table: _ArrivalTable, rows: np.ndarray,
                    itd: np.ndarray, alpha: np.ndarray, starts: np.ndarray, size: int, width: int) -> None:
    """Render ``rows`` of ``table``, ``width`` arrivals each (padding included), on the FFT grid of ``size``
    into ``responses[items]``, at their ``starts``."""
    ear_delays = (table.delays[rows, None, :width] + _ITD_SHARE[:, None] * itd[rows, None, :width]
                  - starts[rows, None, None] / SAMPLE_RATE)
    amplitude = np.repeat(table.amplitude[rows, :width], 2, axis=0)
    spectra = _ear_spectra(_frequency_grid(size), ear_delays.reshape(-1, width), amplitude,
                           alpha[rows, :, :width].reshape(-1, width))
    waves = scipy.fft.irfft(spectra, n=size, axis=1).reshape(len(rows), 2, size)
    for item, start, wave in zip(items, starts[rows], waves, strict=True):
        responses[item, :, start : start + size] = wave


def direction_filters(directions: np.ndarray, heading: int | np.ndarray, size: int) -> np.ndarray:
    """(m, 2, size // 2 + 1) complex64 spectra of the two ears for sound from each of ``directions`` (m, 3),
    at a head facing ``heading`` (one for all, or one per direction).

    The same ITD, shadow and pinna as :func:`early_responses`, on the rfft grid of ``size`` samples: the
    filter a stream from that direction (e.g. the reverberation radiated by an opening) goes through,
    evaluated on that grid. Each ear hears the sound and its pinna echoes delayed by its half of the ITD
    (one sum of six delays per ear) through its shadow.
    """
    angles = head_angles(np.asarray(directions, dtype=float).reshape(-1, 3), heading)
    grid = _frequency_grid(size)
    echo_delays, rho = angles.pinna_echoes()
    arrivals = np.column_stack([np.zeros(len(echo_delays)), echo_delays])  # (m, 6): the sound, then its echoes
    ear_delays = arrivals[:, None, :] + (angles.itd[:, None] * _ITD_SHARE)[:, :, None]  # (m, ear, 6)
    weights = np.broadcast_to(np.r_[1.0, rho].astype(np.float32), (2 * len(arrivals), 1, arrivals.shape[1]))
    filters = _delay_sums(grid, ear_delays.reshape(-1, arrivals.shape[1]), weights).reshape(len(arrivals), 2, -1)
    for ear, alpha in enumerate(angles.shadow_alpha(_EARS[:, None]).astype(np.float32)):
        filters[:, ear] *= grid.pole + alpha[:, None] * grid.pole_zero
    return filters
