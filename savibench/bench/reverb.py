"""Reverberation of a split's homes, measured as an acoustician would: Schroeder T20 per octave band.

In every room of every home, one impulse response from a source near the room's middle to the room's
node farthest from it is measured with :func:`savibench.sim.materials.band_t60`. The figures set against
published furnished dwellings: per room type the median and 90th percentile of the mid-band (500 Hz -
1 kHz) T60 and the median 4 kHz / mid-band ratio, and how many bathrooms are livelier than their home's
median room.
"""

from __future__ import annotations

import numpy as np

from savibench.sim.acoustics import SceneAcoustics
from savibench.sim.materials import MID_BANDS, OCTAVE_BANDS, band_t60
from savibench.sim.presets import SPLIT_SIZES, check_split, get_preset
from savibench.sim.scene import Scene, navigation_scene

_SOURCE_FRACTION = np.array([0.43, 0.47])  # where in the room's plan the source sits (off the symmetry axes)
_SOURCE_HEIGHT = 1.1  # m
_KHZ4 = OCTAVE_BANDS.index(4000)


def room_reverberation(scene: Scene, acoustics: SceneAcoustics | None = None) -> list[tuple[str, np.ndarray]]:
    """(room type, (7,) measured T60 in s per octave band) for every room of ``scene`` that has a node."""
    acoustics = acoustics if acoustics is not None else SceneAcoustics(scene)
    measured = []
    for room in scene.rooms:
        nodes = np.nonzero(scene.node_room == room.id)[0]
        if len(nodes) == 0:
            continue
        x0, y0, x1, y1 = room.bounds
        source = np.array([x0 + (x1 - x0) * _SOURCE_FRACTION[0], y0 + (y1 - y0) * _SOURCE_FRACTION[1], _SOURCE_HEIGHT])
        farthest = int(nodes[np.argmax(np.linalg.norm(scene.node_positions[nodes, :2] - source[:2], axis=1))])
        measured.append((room.type, acoustics.rir(source, farthest, 0)))
    return [(kind, band_t60(rir)) for kind, rir in measured]


def run_reverb_survey(split: str = "val", preset: str = "cpu", limit: int | None = None) -> dict:
    """T60 figures per room type over the homes of ``split`` (the first ``limit`` homes if given)."""
    check_split(split)
    get_preset(preset)
    homes = []
    for index in range(SPLIT_SIZES[split] if limit is None else min(limit, SPLIT_SIZES[split])):
        homes.append(room_reverberation(navigation_scene(split, index, preset)))
    by_type: dict[str, list[np.ndarray]] = {}
    for home in homes:
        for kind, t60 in home:
            by_type.setdefault(kind, []).append(t60)
    table = {kind: _summary(np.array(values)) for kind, values in sorted(by_type.items())}
    lounges = np.array(by_type.get("living_room", []) + by_type.get("bedroom", []))
    livelier = total = 0
    for home in homes:
        median = np.median([_mid(t60) for _, t60 in home])
        baths = [_mid(t60) for kind, t60 in home if kind == "bathroom"]
        livelier += sum(value > median for value in baths)
        total += len(baths)
    return {"split": split, "preset": preset, "homes": len(homes), "by_type": table,
            "living_and_bedrooms": _summary(lounges) if len(lounges) else None,
            "bathrooms_livelier": (livelier, total)}


def _mid(t60: np.ndarray) -> float:
    return float(t60[..., list(MID_BANDS)].mean(axis=-1))


def _summary(t60: np.ndarray) -> dict:
    """Rooms, median and 90th percentile of the mid-band T60, median 4 kHz / mid ratio, median per band."""
    mid = t60[:, list(MID_BANDS)].mean(axis=1)
    return {"rooms": len(t60), "mid_median": float(np.median(mid)), "mid_p90": float(np.percentile(mid, 90)),
            "ratio_4k": float(np.median(t60[:, _KHZ4] / mid)), "bands": np.median(t60, axis=0).tolist()}
