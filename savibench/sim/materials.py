"""Furnished, frequency-dependent absorption of a room, per octave band from 125 Hz to 8 kHz.

A room's surfaces get materials by room type (tiled bathrooms and kitchens, plasterboard walls, wooden,
carpeted or stone floors, curtained windows in living rooms and bedrooms), and its soft furniture adds
equivalent absorption area: beds, sofas, armchairs, cushions, clothes and towels, each its exposed
area (top plus the half of its sides that faces the room) times the coefficient of its material.
The number the layout draws per room (``Room.absorption``, 0.1-0.35 in generated homes) is read as a
furnishing factor f from 0 to 1, and what the objects leave out (rugs, drapes, throws, shelves of books)
is (0.5 + f) times a room type's typical amount, so homes differ in how furnished they are.

Every coefficient is a named entry of the table of typical absorption coefficients in Vorlaender,
*Auralization* (Springer, 2008), its annex, as pyroomacoustics ships it (``pra.materials_data``);
entries tabulated only up to 4 kHz keep their 4 kHz value at 8 kHz. The furniture is absorption
only: it is left out of the acoustic geometry (see :mod:`savibench.sim.acoustics`), and its area is
spread over the room's six surfaces so that the image sources and the Eyring decay both see the
room's total equivalent absorption area per band.

:func:`band_t60` is the matching measurement: Schroeder backward integration per octave band of an
impulse response (pyroomacoustics' octave filter bank and ``measure_rt60``), T20 extrapolated to 60 dB.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import pyroomacoustics as pra

from savibench.errors import unknown
from savibench.sim.head import SAMPLE_RATE
from savibench.sim.types import Room, SceneObject

OCTAVE_BANDS = (125, 250, 500, 1000, 2000, 4000, 8000)  # Hz, centre frequencies
MID_BANDS = (2, 3)  # indices of 500 Hz and 1 kHz, the mid band reverberation times are quoted at
WALLS = ("west", "east", "south", "north", "floor", "ceiling")  # pyroomacoustics' names of a box's faces
_FURNISHING_RANGE = (0.1, 0.35)  # the layout's drawn number, mapped to a furnishing factor 0..1


@dataclass(frozen=True)
class Finish:
    """The surfaces of a room type: material names of Vorlaender's table, with shares of the wall area."""

    floor: str
    walls: tuple[tuple[str, float], ...]  # (material, share of the wall area); shares sum to 1
    ceiling: str
    extras: tuple[tuple[str, float], ...] = ()  # (material, m^2 per m^2 of floor), typical amount


_PLASTER, _TILES, _WINDOW, _CURTAINS = "plasterboard", "ceramic_tiles", "double_glazing_30mm", "curtains_0.2"
_RUG, _DRAPES, _SOFT, _COTTON = "carpet_tufted_9m", "curtains_0.2", "fibre_absorber_2", "curtains_cotton_0.5"
FINISHES: dict[str, Finish] = {
    "living_room": Finish("wood_16mm", ((_PLASTER, 0.85), (_CURTAINS, 0.15)), _PLASTER,
                          ((_RUG, 0.4), (_DRAPES, 0.25), (_SOFT, 0.04), (_COTTON, 0.3))),
    "bedroom": Finish("wood_16mm", ((_PLASTER, 0.85), (_CURTAINS, 0.15)), _PLASTER,
                      ((_RUG, 0.3), (_DRAPES, 0.2), (_SOFT, 0.08), (_COTTON, 0.15))),
    "dining_room": Finish("wood_16mm", ((_PLASTER, 0.9), (_CURTAINS, 0.1)), _PLASTER,
                          ((_RUG, 0.4), (_DRAPES, 0.3), (_SOFT, 0.12), (_COTTON, 0.1))),
    "office": Finish("carpet_6mm_closed_cell_foam", ((_PLASTER, 0.9), (_WINDOW, 0.1)), _PLASTER,
                     ((_DRAPES, 0.3), (_SOFT, 0.12), (_COTTON, 0.3))),
    "kitchen": Finish(_TILES, ((_TILES, 0.3), (_PLASTER, 0.6), (_WINDOW, 0.1)), _PLASTER,
                      (("blinds_half_open", 0.4), ("wood_16mm", 0.6), (_SOFT, 0.15), (_COTTON, 0.15))),
    "bathroom": Finish(_TILES, ((_TILES, 0.7), (_PLASTER, 0.25), (_WINDOW, 0.05)), "hard_surface",
                       ((_DRAPES, 0.5), (_COTTON, 0.25))),
    "laundry": Finish("linoleum_on_concrete", ((_PLASTER, 0.9), (_WINDOW, 0.1)), _PLASTER,
                      ((_COTTON, 0.4), (_SOFT, 0.2))),
    "hallway": Finish("marble_floor", ((_PLASTER, 1.0),), _PLASTER, ((_RUG, 0.5), (_SOFT, 0.15), (_COTTON, 0.25))),
    "gym": Finish("carpet_rubber_5mm", ((_PLASTER, 0.9), (_WINDOW, 0.1)), _PLASTER,
                  (("hanging_absorber_panels_2", 0.2), (_SOFT, 0.2))),
}
# Soft furniture: the material of its exposed surfaces. Hard furniture (tables, cabinets, counters,
# sanitary ware) scatters but hardly absorbs, and is left out.
_UPHOLSTERY = "chairs_upholstered_moderate"
SOFT_FURNITURE: dict[str, str] = {
    "bed": _UPHOLSTERY, "sofa": _UPHOLSTERY, "seating": _UPHOLSTERY, "cushion": _UPHOLSTERY,
    "clothes": "curtains_cotton_0.5", "towel": "curtains_cotton_0.5",
}  # fmt: skip


def table_key() -> list:
    """The finishes and soft-furniture materials as plain lists: part of what an acoustics cache entry is valid for."""
    return [[kind, dataclasses.astuple(finish)] for kind, finish in FINISHES.items()] + sorted(SOFT_FURNITURE.items())


@functools.cache
def coefficients(material: str) -> np.ndarray:
    """(7,) energy absorption coefficients of a named material of Vorlaender's table, 125 Hz - 8 kHz."""
    found = pra.Material(material).energy_absorption
    values = np.asarray(found["coeffs"], dtype=float)
    return np.pad(values, (0, len(OCTAVE_BANDS) - len(values)), mode="edge")


def furnishing_factor(room: Room) -> float:
    """The layout's drawn number of ``room`` as a furnishing factor from 0 (bare) to 1 (fully furnished)."""
    low, high = _FURNISHING_RANGE
    return float(np.clip((room.absorption - low) / (high - low), 0.0, 1.0))


def furniture_area(objects: Iterable[SceneObject]) -> np.ndarray:
    """(7,) equivalent absorption area in m^2 of the soft furniture among ``objects``, per band."""
    area = np.zeros(len(OCTAVE_BANDS))
    for obj in objects:
        if obj.category in SOFT_FURNITURE:
            x0, y0, x1, y1 = obj.footprint
            exposed = (x1 - x0) * (y1 - y0) + (x1 - x0 + y1 - y0) * obj.height
            area += coefficients(SOFT_FURNITURE[obj.category]) * exposed
    return area


def surface_absorption(room: Room, objects: Iterable[SceneObject]) -> dict[str, np.ndarray]:
    """(7,) absorption coefficients of each face of the room's box (:data:`WALLS`), furniture spread over all.

    The total equivalent absorption area per band is the surfaces' own plus the furniture's and the
    furnishing factor's extras; the extras are spread evenly, in area, over the six faces.
    """
    if room.type not in FINISHES:
        raise unknown("room type", room.type, tuple(FINISHES))
    finish = FINISHES[room.type]
    x0, y0, x1, y1 = room.bounds
    floor_area = float((x1 - x0) * (y1 - y0))
    faces = {"west": (y1 - y0) * room.height, "east": (y1 - y0) * room.height,
             "south": (x1 - x0) * room.height, "north": (x1 - x0) * room.height,
             "floor": floor_area, "ceiling": floor_area}
    wall = sum(share * coefficients(material) for material, share in finish.walls)
    own = {name: wall for name in WALLS[:4]} | {"floor": coefficients(finish.floor),
                                                "ceiling": coefficients(finish.ceiling)}
    extra = furniture_area(objects) + (0.5 + furnishing_factor(room)) * floor_area * sum(
        coefficients(material) * per_floor for material, per_floor in finish.extras)
    spread = extra / sum(faces.values())
    return {name: np.clip(own[name] + spread, 0.0, 0.95) for name in WALLS}


def pra_materials(absorption: dict[str, np.ndarray]) -> dict[str, pra.Material]:
    """pyroomacoustics materials of a box's faces from (7,) coefficients per face."""
    return {name: pra.Material({"coeffs": values.tolist(), "center_freqs": list(OCTAVE_BANDS)})
            for name, values in absorption.items()}


@functools.cache
def _octave_filters() -> pra.acoustics.OctaveBandsFactory:
    return pra.acoustics.OctaveBandsFactory(base_frequency=OCTAVE_BANDS[0], fs=SAMPLE_RATE, n_fft=512)


def octave_split(signal: np.ndarray) -> np.ndarray:
    """(7, ..., n) octave bands of ``signal`` (..., n) along its last axis; they sum back to it within -20 dB."""
    flat = np.asarray(signal, dtype=float).reshape(-1, np.shape(signal)[-1])
    bands = np.stack([_octave_filters().analysis(row) for row in flat])  # (rows, n, 7)
    return np.moveaxis(bands, -1, 0).reshape(len(OCTAVE_BANDS), *np.shape(signal))


def band_t60(rir: np.ndarray) -> np.ndarray:
    """(7,) reverberation time in s per octave band of a (2, n) or (n,) impulse response.

    Schroeder backward integration of the band's energy (both ears summed), fitted from -5 to -25 dB
    and extrapolated to -60 dB (T20), by pyroomacoustics' ``measure_rt60``.
    """
    bands = octave_split(np.atleast_2d(rir))
    # measure_rt60 integrates h^2; the ears' energies add, so feed it the root of their sum.
    return np.array([pra.experimental.measure_rt60(np.sqrt((band**2).sum(axis=0)), fs=SAMPLE_RATE, decay_db=20)
                     for band in bands])
