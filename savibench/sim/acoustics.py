"""Binaural room impulse responses for (source position, receiver node, heading): rooms and portals.

The model, as game and VR audio engines build it:

* **Inside a room** the early sound is the image-source model of a rectangular box (pyroomacoustics
  ``ShoeBox`` with the room's absorption). In a box every image is an affine map of the source,
  ``image = sign * source + offset`` per axis, with a damping that does not depend on where the
  source is; the map is read once per room from two pyroomacoustics runs and then evaluated for any
  source. The order (6-10) is the lowest that leaves no image missing closer than the hand-over
  distance (where about ``EARLY_IMAGES`` images lie); farther images give way to the late tail.
* **Between rooms** sound follows the shortest chain of doorways (Dijkstra over a graph of doorways
  whose edges are in-room distances) and crosses each opening at the point that minimises the path,
  so a straight line through an opening is neither bent nor attenuated. It re-enters the listener's
  room as a virtual source at the last opening, delayed by the total path length / c, spread as
  1 / (total path length), and attenuated by a diffraction loss of ``DIFFRACTION_DB_PER_DEGREE`` per
  degree of bending at every doorway: 0 dB on a straight line, 11 dB for a right-angle turn, a
  broadband linear stand-in for the shadow-zone loss of a wedge at mid frequencies. Every doorway of
  the listener's room gets such a virtual source, reached by a chain that avoids the listener's
  room; its image sources in that room each pay the loss of their own bend at the opening.
* **Through openings, the far room's reverberation** (coupled rooms: Kuttruff, *Room Acoustics*, 5th
  ed., 2009, on coupled rooms; Cremer & Mueller, *Principles and Applications of Room Acoustics*, vol. 1).
  Each opening of the listener's room on a chain to the source is a window onto the diffuse field of
  the room beyond it. That field is the source room's (per metre of path, 4 pi / V exp(-13.8 d / c T60),
  which integrates to 16 pi / A), carried down the chain with the coupling loss S_opening / A of every
  further room, and it decays at the far room's T60 per octave band. The listener receives the share
  Omega / 4 pi of it, Omega the solid angle the opening (its full width and height) subtends, from the
  opening's direction through the head model, starting when the direct sound reaches the listener
  through that opening. It is rendered as scene-fixed noise under that envelope, apart from the tail's.
  The share this radiation adds to the listener room's own diffuse field is left out.
* **The late tail** is noise, decorrelated between the ears, fixed by the scene and the same for the
  four headings at a node (a diffuse field does not change as the head turns), under the
  statistical image-source envelope: energy 4 pi c / V * exp(-13.8 t / T60) per unit time, per octave
  band with the band's Eyring T60 (with air absorption) of the listener's room, scaled to the energy of
  the images in the last ``MATCH_DISTANCE`` before the hand-over. Early images fade out and the tail
  fades in, in energy, over ``CROSSFADE_DISTANCE``, so the decay continues without a step. In long
  rooms the hand-over moves out to ``EARLY_SPAN`` past the first arrival, so a far direct sound is
  never lost.
* **Absorption** is per octave band, 125 Hz - 8 kHz, from materials by room type and the soft
  furniture in the room (:mod:`savibench.sim.materials`, Vorlaender's table as pyroomacoustics ships
  it), on pyroomacoustics' multi-band ``ShoeBox``. Early images carry the mid-band (500 Hz - 1 kHz)
  damping: their spectrum is flat, and the frequency dependence is in the tail and the openings' field.
* **Binaural rendering** uses Brown & Duda's structural head model (:mod:`savibench.sim.head`):
  Woodworth's ITD, their one-pole/one-zero head shadow per ear and their pinna echoes, applied in the
  frequency domain with exact fractional delays.

Furniture is left out of the acoustic geometry: walls, floors, ceilings and doorways alone shape
the sound, and furniture only absorbs. The source room's discrete reflections are not carried through
doorways into other rooms; its reverberation is, as the openings' field above.
Pressure is normalised to 1 at 1 m in free field.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import zlib
from collections import OrderedDict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyroomacoustics as pra
import scipy.fft
import scipy.integrate
from scipy.sparse.csgraph import shortest_path

from savibench.errors import SavibenchError
from savibench.sim.cache import cache_dir, load_entry, save_entry
from savibench.sim.head import EARLY_MARGIN, SAMPLE_RATE, SPEED_OF_SOUND, direction_filters, early_responses
from savibench.sim.materials import (
    MID_BANDS,
    SOFT_FURNITURE,
    WALLS,
    octave_split,
    pra_materials,
    surface_absorption,
    table_key,
)
from savibench.sim.presets import GENERATOR_VERSION
from savibench.sim.types import EAR_HEIGHT, Doorway, Room, SceneObject

if TYPE_CHECKING:
    from savibench.sim.scene import Scene

ACOUSTICS_VERSION = "a2"


def simulator_versions() -> dict[str, str]:
    """The versions of the homes' generator and of these acoustics, as results and run files record them."""
    return {"generator_version": GENERATOR_VERSION, "acoustics_version": ACOUSTICS_VERSION}


UNRECORDED_ACOUSTICS = "a1"
"""The acoustics of whatever records no acoustics version: everything made before the version was recorded."""


def acoustics_recorded(record: dict) -> str:
    """The acoustics version ``record`` names (a results file's ``simulator``, a run file's, a leaderboard entry):
    its ``acoustics_version``, or :data:`UNRECORDED_ACOUSTICS` where it has none."""
    return record.get("acoustics_version") or UNRECORDED_ACOUSTICS


def versions_text(homes: str = GENERATOR_VERSION, acoustics: str = ACOUSTICS_VERSION) -> str:
    """'homes g4, acoustics a2': how results, figures and the report name what something was made on (by default
    what this simulator builds)."""
    return f"homes {homes}, acoustics {acoustics}"


# 1 s: the longest mid-band Eyring T60 of generated rooms (tiled kitchens, bathrooms) is about 1.4 s, and T20 needs
# the decay down to -25 dB (0.42 T60) while truncating the Schroeder integral still costs nothing
# there; test rooms up to T60 = 1.7 s keep the bias below 5%.
RIR_LENGTH = 16000
EARLY_IMAGES = 120  # images expected closer than the hand-over distance
MAX_ORDERS = range(6, 11)  # image-source orders tried, lowest first
CROSSFADE_DISTANCE = 2.0  # m of path over which early images hand over to the tail
EARLY_SPAN = 6.0  # m; the early part always reaches this far past the first arrival (long rooms)
MATCH_DISTANCE = 4.0  # m of early images before the hand-over that set the tail's level
DIFFRACTION_DB_PER_DEGREE = 0.12
MIN_DISTANCE = 0.25  # m; closer sources are rendered as if at this distance
RIR_CACHE_SIZE = 128  # RIRs (128 kB each) kept in memory per scene
_TRAVELLED = SPEED_OF_SOUND * np.arange(RIR_LENGTH) / SAMPLE_RATE  # m of path at each sample
_STREAM_ONSET = 1.0  # m of path over which an opening's reverberation fades in
_AIR_ABSORPTION = np.array(pra.parameters.Physics().get_air_absorption()["coeffs"])  # energy, 1/m per band (Vorlaender)
_PLACEHOLDER_MATERIAL = pra.Material(0.2)  # for pyroomacoustics runs that only read the image lattice
_ROOM_ARRAYS = ("image_sign", "image_offset", "image_damping", "image_order", "wall_keep")


def eyring_t60(volume: float, surface: float, absorption: float | np.ndarray,
               air: float | np.ndarray = 0.0) -> float | np.ndarray:
    """Eyring reverberation time in seconds: 0.161 V / (-S ln(1 - absorption) + 4 m V), ``air`` = m in 1/m."""
    return 0.161 * volume / (-surface * np.log1p(-np.asarray(absorption)) + 4.0 * np.asarray(air) * volume)


@dataclass
class RoomAcoustics:
    """Per-room precomputation: the box, its Eyring T60 per octave band and its image-source lattice.

    Image ``i`` of a source at local position ``s`` (metres from the room's lower corner) lies at
    ``image_sign[i] * s + image_offset[i]``. Images up to ``max_order`` are rendered; those of the
    next order only tell how far the rendered set is complete. ``wall_keep[i, w]`` is False for images
    that coincide with a less reflected one when the source sits on vertical wall ``w`` (west, east,
    south, north). Images carry the mid-band (500 Hz - 1 kHz) damping; the late tail decays per band.
    """

    room_id: int
    origin: np.ndarray  # (3,) lower corner, m
    dims: np.ndarray  # (3,) box size, m
    t60: np.ndarray  # (7,) s, Eyring with air absorption, per octave band of materials.OCTAVE_BANDS
    max_order: int
    handover_distance: float  # m; images closer than this (or than EARLY_SPAN past the first) are rendered
    image_sign: np.ndarray  # (n, 3) int8
    image_offset: np.ndarray  # (n, 3) m
    image_damping: np.ndarray  # (n,) pressure factor of the reflections, mid band
    image_order: np.ndarray  # (n,) number of reflections, up to max_order + 1
    wall_keep: np.ndarray  # (n, 4) bool

    @functools.cached_property
    def volume(self) -> float:
        """Air volume in m^3."""
        return float(np.prod(self.dims))

    @functools.cached_property
    def mid_t60(self) -> float:
        """Reverberation time in s at mid band: the mean of the 500 Hz and 1 kHz bands."""
        return float(self.t60[list(MID_BANDS)].mean())

    @functools.cached_property
    def absorption_area(self) -> np.ndarray:
        """(7,) equivalent absorption area in m^2 per band, Sabine's 0.161 V / T60 of the band."""
        return 0.161 * self.volume / self.t60

    @functools.cached_property
    def beyond(self) -> np.ndarray:
        """(n,) bool: the images above ``max_order``, which only tell how far the rendered set is complete."""
        return self.image_order > self.max_order


def _pra_images(dims: np.ndarray, order: int, source: np.ndarray,
                materials: dict[str, pra.Material] | None = None) -> tuple[np.ndarray, ...]:
    """pyroomacoustics images (n, 3), mid-band damping (n,), orders (n,) and lattice indices (n, 3), by lattice.

    Without ``materials`` only the geometry is meant (the damping is of a placeholder absorption): the
    lattice does not depend on the walls' materials, and one band is cheaper to set up than seven.
    """
    materials = materials if materials is not None else _PLACEHOLDER_MATERIAL
    room = pra.ShoeBox(dims, fs=SAMPLE_RATE, max_order=order, materials=materials)
    room.add_source(source)
    room.add_microphone(dims / 2)
    room.image_source_model()
    found = room.sources[0]
    by_lattice = np.lexsort(found.orders_xyz)
    damping = found.damping[list(MID_BANDS)].mean(axis=0) if len(found.damping) > 1 else found.damping[0]
    return (found.images[:, by_lattice].T, damping[by_lattice], found.orders[by_lattice],
            found.orders_xyz[:, by_lattice].T)


def _completeness_radius(dims: np.ndarray, order: int) -> float:
    """Distance within which no image above ``order`` lies, for any source and receiver in the box."""
    _, _, orders, lattice = _pra_images(dims, order + 1, dims * 0.5)
    cells_between = np.clip(np.abs(lattice[orders == order + 1]) - 1, 0, None) * dims
    return float(np.sqrt((cells_between**2).sum(axis=1)).min())


def _wall_keep(sign: np.ndarray, offset: np.ndarray, orders: np.ndarray, dims: np.ndarray) -> np.ndarray:
    """(n, 4): for a source on each vertical wall, keep the least reflected image at each position."""
    keep = np.zeros((len(sign), 4), dtype=bool)
    for wall in range(4):
        source = dims * np.array([0.37, 0.41, 0.53])
        source[wall // 2] = dims[wall // 2] * (wall % 2)
        # Images of a point on a wall lie at whole boxes along its axis and at generic fractions
        # along the others, so rounding to a thousandth of the box groups coincident ones exactly.
        cells = np.round((sign * source + offset) / dims * 1000).astype(np.int64)
        group = np.unique(cells, axis=0, return_inverse=True)[1].ravel()
        by_group = np.lexsort((orders, group))
        keep[by_group[np.r_[True, np.diff(group[by_group]) != 0]], wall] = True
    return keep


def room_acoustics(room: Room, objects: Iterable[SceneObject] = ()) -> RoomAcoustics:
    """A room's acoustic precomputation, from pyroomacoustics runs on the box of its wall lines.

    ``objects`` are the room's furniture: their soft surfaces add absorption (:mod:`savibench.sim.materials`).
    """
    x0, y0, x1, y1 = room.bounds
    dims = np.array([x1 - x0, y1 - y0, room.height], dtype=float)
    faces = dict(zip(WALLS, np.repeat(dims[[1, 0, 0]] * dims[[2, 2, 1]], 2), strict=True))
    absorption = surface_absorption(room, objects)
    mean_absorption = sum(faces[name] * absorption[name] for name in WALLS) / sum(faces.values())
    t60 = eyring_t60(float(np.prod(dims)), sum(faces.values()), mean_absorption, _AIR_ABSORPTION)
    target = (3.0 * float(np.prod(dims)) * EARLY_IMAGES / (4.0 * np.pi)) ** (1 / 3)
    for order in MAX_ORDERS:
        complete = _completeness_radius(dims, order)
        if complete >= target:
            break
    first, second = dims * np.array([0.31, 0.43, 0.37]), dims * np.array([0.62, 0.27, 0.71])
    images, damping, orders, _ = _pra_images(dims, order + 1, first, pra_materials(absorption))
    sign = np.round((_pra_images(dims, order + 1, second)[0] - images) / (second - first))
    offset = images - sign * first
    return RoomAcoustics(room.id, np.array([x0, y0, 0.0]), dims, t60, order, min(target, complete),
                         sign.astype(np.int8), offset, damping.astype(np.float64), orders.astype(np.int16),
                         _wall_keep(sign, offset, orders, dims))


@dataclass
class _Emitter:
    """A source as the listener's room sees it: the real one, or a virtual one at a doorway."""

    position: np.ndarray  # (3,) m
    pre_distance: float  # m of path before this point
    loss_db: float  # diffraction loss at the doorways before the last one
    wall: int  # wall of the listener's room the virtual source sits on (west, east, south, north); -1: real
    incoming: np.ndarray | None  # (3,) unit direction of travel into the last opening
    opening: _Opening | None = None  # the reverberation of the room beyond the last opening; None: real


@dataclass
class _Opening:
    """The reverberant field of the room beyond an opening of the listener's room (coupled rooms)."""

    door: Doorway  # the opening, in a wall of the listener's room
    source_room: int  # index of the room holding the source, whose reverberation feeds the chain
    far_room: int  # index of the room on the opening's far side
    coupling: np.ndarray  # (7,) energy ratio of the far room's field to the source room's, per band
    delay_distance: float  # m of path from the source to the opening


def _shortest_crossings(start: np.ndarray, end: np.ndarray, doors: list[Doorway]) -> np.ndarray:
    """(m, 2) points on the chain's openings that minimise the 2-D path start -> ... -> end.

    Coordinate descent on a convex problem: each point moves to its exact minimiser given its
    neighbours (the straight line to one neighbour mirrored across the wall), clipped to the opening.
    In Python floats: a chain has a few points, for which array operations cost more than the arithmetic.
    """
    points = [[float(value) for value in door.center] for door in doors]
    start, end = [float(value) for value in start], [float(value) for value in end]
    for _ in range(50):
        moved = 0.0
        for k, door in enumerate(doors):
            along = 0 if door.axis == 0 else 1  # coordinate that runs along the wall
            before = start if k == 0 else points[k - 1]
            after = end if k == len(doors) - 1 else points[k + 1]
            line = door.center[1 - along]
            gaps = abs(before[1 - along] - line), abs(after[1 - along] - line)
            share = gaps[0] / sum(gaps) if sum(gaps) > 1e-12 else 0.5
            lo, hi = door.center[along] - door.width / 2, door.center[along] + door.width / 2
            target = min(max(before[along] + (after[along] - before[along]) * share, lo), hi)
            moved, points[k][along] = max(moved, abs(target - points[k][along])), target
        if moved < 1e-7:
            break
    return np.array(points)


def _bend_degrees(incoming: np.ndarray, outgoing: np.ndarray) -> np.ndarray:
    """Angle in degrees between unit directions of travel, over the last axis."""
    return np.degrees(np.arccos(np.clip((incoming * outgoing).sum(axis=-1), -1.0, 1.0)))


def _unit_tail_energy(inside: np.ndarray, pre_distance: float, room: RoomAcoustics,
                      t60: float | np.ndarray | None = None) -> np.ndarray:
    """Statistical late energy per metre of path, ``inside`` metres into the room after ``pre_distance``.

    Image sources fill space at 4 pi d^2 / V per metre; each carries (1 / (pre + d))^2 and loses
    energy at the Eyring rate, 13.8 / (c T60) per metre. ``t60`` (default the mid band's) may be (7, 1)
    for one row per band.
    """
    spread = (inside / np.maximum(inside + pre_distance, MIN_DISTANCE)) ** 2
    t60 = room.mid_t60 if t60 is None else t60
    return 4 * np.pi / room.volume * spread * np.exp(-13.8 * inside / (SPEED_OF_SOUND * t60))


_SPAN_SHARES = np.linspace(0.0, 1.0, 9)  # where the tail's energy is sampled over the matched span


def _span_tail_energy(begin: float, end: float, pre_distance: float, room: RoomAcoustics) -> float:
    """Statistical late energy between ``begin`` and ``end`` metres into the room: the trapezoid rule
    over 9 points of :func:`_unit_tail_energy`."""
    energy = _unit_tail_energy(begin + (end - begin) * _SPAN_SHARES, pre_distance, room)
    return float(scipy.integrate.trapezoid(energy, dx=(end - begin) / (len(energy) - 1)))


def _solid_angle(door: Doorway, receiver: np.ndarray) -> float:
    """Solid angle in sr that the opening (a vertical rectangle on its wall line) subtends at ``receiver``.

    The exact rectangle formula: with the receiver's foot on the wall plane as origin, the rectangle
    [u1, u2] x [z1, z2] at distance D subtends sum of +-atan(u z / (D sqrt(D^2 + u^2 + z^2))) over corners.
    """
    along = 0 if door.axis == 0 else 1
    depth = max(abs(receiver[1 - along] - door.center[1 - along]), 0.05)
    u = np.array([door.center[along] - door.width / 2, door.center[along] + door.width / 2]) - receiver[along]
    z = np.array([0.0, door.height]) - receiver[2]
    corner = np.arctan(np.outer(u, z) / (depth * np.sqrt(depth**2 + u[:, None] ** 2 + z[None] ** 2)))
    return float(corner[1, 1] - corner[0, 1] - corner[1, 0] + corner[0, 0])


def _geometry_key(scene: Scene) -> str:
    """Everything the acoustics depend on, as text: it seeds the tail noise and validates cache entries."""
    rooms = [[r.id, r.type, list(r.bounds), r.height, r.absorption] for r in scene.rooms]
    doors = [[d.id, list(d.rooms), list(d.center), d.axis, d.width, d.height] for d in scene.doorways]
    soft = [[o.category, o.room, list(o.footprint), o.height] for o in scene.objects if o.category in SOFT_FURNITURE]
    return json.dumps({"version": ACOUSTICS_VERSION, "rooms": rooms, "doorways": doors, "soft_furniture": soft,
                       "materials": table_key()})


def acoustics_cache_path(scene: Scene) -> Path:
    """Default cache entry of a scene's acoustics, keyed by its content hash and :data:`ACOUSTICS_VERSION`."""
    return cache_dir() / "acoustics" / ACOUSTICS_VERSION / f"{scene.content_hash}.npz"


@functools.lru_cache(maxsize=48)
def _band_decay_cached(rate: tuple[float, ...]) -> np.ndarray:
    return np.exp(-np.outer(rate, _TRAVELLED).astype(np.float32))  # float32 exp: vectorised, within 1e-6


def _band_decay(rate: np.ndarray) -> np.ndarray:
    """(7, RIR_LENGTH) float32 exp(-k_b d) at every sample's path length d, for per-metre rates ``rate``;
    cached (the rates are a room's, or half of them for amplitudes)."""
    return _band_decay_cached(tuple(float(value) for value in rate))


class SceneAcoustics:
    """Per-scene acoustic precomputation and an in-memory LRU of recent binaural RIRs.

    >>> acoustics = SceneAcoustics.load(scene)                    # doctest: +SKIP
    >>> rir = acoustics.rir((3.2, 1.5, 0.8), node=12, heading=0)  # (2, RIR_LENGTH), left ear first
    """

    def __init__(self, scene: Scene, _entry: tuple[dict[str, np.ndarray], dict] | None = None) -> None:
        self.scene = scene
        if _entry is None:
            self.rooms = tuple(room_acoustics(room, [obj for obj in scene.objects if obj.room == room.id])
                               for room in scene.rooms)
            self._portal_distance, self._portal_previous = self._portal_graph()
            seed = int.from_bytes(hashlib.sha256(_geometry_key(scene).encode()).digest()[:8], "little")
            self._noise = np.random.default_rng(seed).standard_normal((2, 2 * RIR_LENGTH)).astype(np.float32)
        else:
            arrays, meta = _entry
            ends = np.cumsum([0] + [room["images"] for room in meta["rooms"]])
            self.rooms = tuple(RoomAcoustics(
                room["room_id"], np.array(room["origin"]), np.array(room["dims"]), np.array(room["t60"]),
                room["max_order"], room["handover_distance"], *(arrays[name][lo:hi] for name in _ROOM_ARRAYS))
                for room, lo, hi in zip(meta["rooms"], ends[:-1], ends[1:], strict=True))
            self._portal_distance = arrays["portal_distance"]
            self._portal_previous = arrays["portal_previous"]
            self._noise = arrays["tail_noise"]
        # Octave bands of the noise, (7, 2, n): each band of the tail decays at its own rate.
        self._band_noise = octave_split(self._noise).astype(np.float32)
        self._room_index = {room.id: k for k, room in enumerate(scene.rooms)}
        self._recent: OrderedDict[tuple, np.ndarray] = OrderedDict()
        self._paths: OrderedDict[tuple, tuple] = OrderedDict()

    def _portal_graph(self) -> tuple[np.ndarray, np.ndarray]:
        """Per listener room, shortest doorway-to-doorway paths that do not cross that room."""
        doors, count = self.scene.doorways, len(self.scene.doorways)
        centres = np.array([door.center for door in doors], dtype=float).reshape(count, 2)
        distance = np.full((len(self.scene.rooms), count, count), np.inf)
        previous = np.full(distance.shape, -9999, dtype=np.int32)
        for listener_index, listener in enumerate(self.scene.rooms):
            weights = np.zeros((count, count))
            for room in self.scene.rooms:
                if room.id == listener.id:
                    continue
                members = [k for k, door in enumerate(doors) if room.id in door.rooms]
                for a in members:
                    gaps = np.linalg.norm(centres[members] - centres[a], axis=1)
                    weights[a, members] = np.where(np.array(members) == a, 0.0, np.maximum(gaps, 1e-6))
            if count:
                distance[listener_index], previous[listener_index] = shortest_path(
                    weights, directed=False, return_predecessors=True)
        return distance, previous

    def save(self, path: Path | None = None) -> Path:
        """Write the precomputation, atomic and checksummed, to ``path`` or :func:`acoustics_cache_path`."""
        path = Path(path) if path is not None else acoustics_cache_path(self.scene)
        arrays = {name: np.concatenate([getattr(room, name) for room in self.rooms]) for name in _ROOM_ARRAYS}
        arrays.update(portal_distance=self._portal_distance, portal_previous=self._portal_previous,
                      tail_noise=self._noise)
        scalars = [f.name for f in dataclasses.fields(RoomAcoustics) if f.name not in _ROOM_ARRAYS]
        rooms = [{name: np.asarray(getattr(room, name)).tolist() for name in scalars}
                 | {"images": len(room.image_sign)} for room in self.rooms]
        save_entry(path, arrays, {"geometry": _geometry_key(self.scene), "rooms": rooms})
        return path

    @classmethod
    def load(cls, scene: Scene, path: Path | None = None) -> SceneAcoustics:
        """The scene's acoustics from its cache entry; built and saved when missing, stale or corrupt."""
        path = Path(path) if path is not None else acoustics_cache_path(scene)
        entry = load_entry(path)
        if entry is not None and entry[1].get("geometry") == _geometry_key(scene):
            return cls(scene, entry)
        acoustics = cls(scene)
        acoustics.save(path)
        return acoustics

    def _checked(self, source_xyz: object, node: object, heading: object) -> tuple[np.ndarray, int, int, int]:
        """(source rounded to 1 mm, its room id, node, heading), or a one-line error naming the range."""
        count = self.scene.num_nodes
        if isinstance(node, bool) or not isinstance(node, int | np.integer) or not 0 <= node < count:
            raise SavibenchError(f"receiver node {node!r} is not a node of scene {self.scene.scene_id}: "
                                 f"allowed 0..{count - 1}.")
        if isinstance(heading, bool) or not isinstance(heading, int | np.integer) or not 0 <= heading < 4:
            raise SavibenchError(f"heading {heading!r} is invalid: allowed 0, 1, 2, 3 "
                                 "(0 faces +x, 1 faces +y, 2 faces -x, 3 faces -y).")
        source = np.round(np.asarray(source_xyz, dtype=float), 3)
        if source.shape != (3,) or not np.all(np.isfinite(source)):
            raise SavibenchError(f"source position {source_xyz!r} is not a finite (x, y, z) point in metres.")
        for room in self.scene.rooms:
            if room.contains(source[0], source[1]) and 0.0 <= source[2] <= room.height:
                return source, room.id, int(node), int(heading)
        extent = max(r.bounds[2] for r in self.scene.rooms), max(r.bounds[3] for r in self.scene.rooms)
        raise SavibenchError(f"source position {tuple(source.tolist())} is outside every room of scene "
                             f"{self.scene.scene_id}: allowed x in 0..{extent[0]}, y in 0..{extent[1]}, "
                             "z between floor and ceiling.")

    def _emitters(self, source: np.ndarray, source_room: int, receiver: np.ndarray,
                  listener: int) -> list[_Emitter]:
        """The real source when it shares the listener's room, else one virtual source per doorway."""
        if source_room == listener:
            return [_Emitter(source, 0.0, 0.0, -1, None)]
        doors, row = self.scene.doorways, self._room_index[listener]
        exits = [k for k, door in enumerate(doors) if source_room in door.rooms]
        emitters = []
        for entry in (k for k, door in enumerate(doors) if listener in door.rooms):
            costs = [np.hypot(*(source[:2] - doors[k].center)) + self._portal_distance[row, k, entry]
                     for k in exits]
            if exits and np.isfinite(min(costs)):
                exit_door, chain = exits[int(np.argmin(costs))], [entry]
                while chain[-1] != exit_door:
                    chain.append(int(self._portal_previous[row, exit_door, chain[-1]]))
                ordered = [doors[k] for k in reversed(chain)]
                emitter = self._virtual_source(source, receiver, ordered, self.scene.rooms[row])
                emitter.opening = self._opening(ordered, source_room, emitter.pre_distance)
                emitters.append(emitter)
        return emitters

    def _opening(self, chain: list[Doorway], source_room: int, pre_distance: float) -> _Opening:
        """The far room of ``chain``'s last opening and its coupling to the source's room, per band.

        Coupled-room theory (Kuttruff, *Room Acoustics*, on coupled rooms; Cremer & Mueller): a room
        fed only through an opening of area S from a room whose diffuse energy density is w settles at
        w S / A, A its equivalent absorption area. Along a chain the ratios multiply, one per room
        beyond the source's.
        """
        room_id, coupling = source_room, np.ones(len(self.rooms[0].t60))
        for door in chain[:-1]:
            room_id = door.rooms[1] if door.rooms[0] == room_id else door.rooms[0]
            coupling = coupling * door.width * door.height / self.rooms[self._room_index[room_id]].absorption_area
        return _Opening(chain[-1], self._room_index[source_room], self._room_index[room_id],
                        np.minimum(coupling, 1.0), pre_distance)

    @staticmethod
    def _virtual_source(source: np.ndarray, receiver: np.ndarray, chain: list[Doorway],
                        room: Room) -> _Emitter:
        """The virtual source at the last opening of ``chain``; heights vary linearly along the path."""
        plan = np.vstack([source[:2], _shortest_crossings(source[:2], receiver[:2], chain), receiver[:2]])
        steps = np.diff(plan, axis=0)
        travelled = np.r_[0.0, np.cumsum(np.hypot(steps[:, 0], steps[:, 1]))]
        heights = source[2] + (receiver[2] - source[2]) * travelled / max(travelled[-1], 1e-9)
        points = np.column_stack([plan, heights])
        points[1:-1, 2] = np.minimum(points[1:-1, 2], [door.height for door in chain])
        legs = np.diff(points, axis=0)
        lengths = np.sqrt(np.einsum("ij,ij->i", legs, legs))
        legs /= np.maximum(lengths, 1e-12)[:, None]
        along = 0 if chain[-1].axis == 0 else 1
        low, high = room.bounds[1 - along], room.bounds[3 - along]
        line = chain[-1].center[1 - along]
        wall = 2 * (1 - along) + int(abs(line - low) > abs(line - high))
        pre = float(lengths[:-1].sum())  # the legs up to the last opening
        loss = DIFFRACTION_DB_PER_DEGREE * float(_bend_degrees(legs[:-2], legs[1:-1]).sum())
        return _Emitter(points[-2], pre, loss, wall, legs[-2])

    @staticmethod
    def _arrivals(emitter: _Emitter, receiver: np.ndarray, room: RoomAcoustics) -> tuple:
        """Early arrivals of one emitter: directions (n, 3) from the ear, delays (n,) s, amplitudes (n,);
        then the emitter's hand-over distance and the tail level that continues its images."""
        images = room.image_sign * (emitter.position - room.origin) + room.image_offset
        towards = images - (receiver - room.origin)
        distance = np.maximum(np.sqrt(np.einsum("ij,ij->i", towards, towards)), MIN_DISTANCE)
        beyond = room.beyond
        rendered = ~beyond & room.wall_keep[:, emitter.wall] if emitter.wall >= 0 else ~beyond
        first = distance[rendered].min()
        handover = min(max(room.handover_distance, first + EARLY_SPAN), distance[beyond].min())
        chosen = rendered & (distance < handover)
        distance, directions = distance[chosen], towards[chosen] / distance[chosen, None]
        loss_db = np.full(len(distance), emitter.loss_db)
        if emitter.incoming is not None:  # each image leaves the opening in its own direction
            departure = -directions * room.image_sign[chosen]
            loss_db += DIFFRACTION_DB_PER_DEGREE * _bend_degrees(emitter.incoming, departure)
        path = emitter.pre_distance + distance
        amplitude = room.image_damping[chosen] * 10 ** (-loss_db / 20) / path
        # The tail carries on at the level of the images just before the hand-over (the first
        # arrival excluded), so diffraction, half-space radiation and long rooms need no extra model.
        matched = distance > max(handover - MATCH_DISTANCE, first + 0.5)
        expected = _span_tail_energy(max(handover - MATCH_DISTANCE, first + 0.5), handover, emitter.pre_distance, room)
        tail_gain = float((amplitude[matched] ** 2).sum() / expected) if expected > 0 else 0.0
        fade = np.clip((distance - handover) / CROSSFADE_DISTANCE + 1.0, 0.0, 1.0)
        return directions, path / SPEED_OF_SOUND, amplitude * np.cos(np.pi / 2 * fade), handover, tail_gain

    @staticmethod
    def _tail_envelope(emitters: list[_Emitter], handovers: list[float], gains: list[float],
                       room: RoomAcoustics) -> np.ndarray:
        """(7, RIR_LENGTH) float32 amplitude envelope of the late reverberation per octave band: the
        statistical energy of each emitter's share, decaying at the band's T60, faded in over its
        hand-over. Heading-independent, so cached with the path.

        Band b of emitter e decays as exp(-k_b (d - pre_e)) = exp(-k_b d) exp(k_b pre_e), so the sum over
        emitters is a sum of the emitters' band-free shapes weighted per band.
        """
        rate = 13.8 / (SPEED_OF_SOUND * room.t60)  # per metre of path, per band
        shapes = np.zeros((len(emitters), RIR_LENGTH), dtype=np.float32)
        for row, (emitter, handover, gain) in enumerate(zip(emitters, handovers, gains, strict=True)):
            fade_from = emitter.pre_distance + handover - CROSSFADE_DISTANCE
            begin, end = np.searchsorted(_TRAVELLED, [fade_from, fade_from + CROSSFADE_DISTANCE])
            inside = _TRAVELLED[begin:] - emitter.pre_distance
            shape = shapes[row, begin:]
            np.divide(inside, np.maximum(inside + emitter.pre_distance, MIN_DISTANCE), out=shape, casting="same_kind")
            np.square(shape, out=shape)
            shape *= gain * 4 * np.pi / room.volume * (SPEED_OF_SOUND / SAMPLE_RATE)
            shape[: end - begin] *= np.sin(np.pi / 2 * (_TRAVELLED[begin:end] - fade_from) / CROSSFADE_DISTANCE) ** 2
        pre = np.array([emitter.pre_distance for emitter in emitters])
        # Broadcast and summed in order, not a matrix product: BLAS takes ten times longer over one emitter.
        factors = np.exp(np.outer(rate, pre)).astype(np.float32)
        weights = factors[:, :1] * shapes[0]
        for row in range(1, len(emitters)):
            weights += factors[:, row : row + 1] * shapes[row]
        weights *= _band_decay(rate)
        return np.sqrt(weights, out=weights)

    def _tail(self, envelope: np.ndarray, key: tuple) -> np.ndarray:
        """(2, RIR_LENGTH) late reverberation: scene-fixed noise bands at an offset drawn from ``key``,
        each under its band's ``envelope`` row."""
        start = zlib.crc32(repr(key).encode()) % RIR_LENGTH
        noise = self._band_noise[:, :, start : start + RIR_LENGTH]
        tail = noise[0] * envelope[0]  # band by band: faster here than einsum's strided sum over the bands
        for band in range(1, len(envelope)):
            tail += noise[band] * envelope[band]
        return tail

    def _opening_stream(self, opening: _Opening, receiver: np.ndarray, key: tuple) -> tuple[np.ndarray, np.ndarray]:
        """The far room's reverberation radiated by an opening towards ``receiver``: the unit direction (3,)
        it arrives from and its pressure (RIR_LENGTH,) float32, before the head.

        The opening is a window onto the far room's diffuse field, of which it passes the share
        Omega / 4 pi, Omega the solid angle it subtends at the listener. Per metre of path d that field
        carries coupling * 4 pi c T_s / (13.8 V_s) * k exp(-k (d - r)), k = 13.8 / (c T_far) per band:
        the source room's diffuse energy (its integral), moved down the chain and decaying at the far
        room's rate, from when the direct sound reaches the opening (r: opening to listener).
        """
        door = opening.door
        aim = np.array([*door.center, min(receiver[2], door.height)]) - receiver
        distance = float(np.linalg.norm(aim))
        source_room, far_room = self.rooms[opening.source_room], self.rooms[opening.far_room]
        diffuse = 4 * np.pi * SPEED_OF_SOUND * source_room.t60 / (13.8 * source_room.volume)
        rate = 13.8 / (SPEED_OF_SOUND * far_room.t60)
        share = _solid_angle(door, receiver) / (4 * np.pi)
        level = np.sqrt(share * opening.coupling * diffuse * rate * (SPEED_OF_SOUND / SAMPLE_RATE))
        # Amplitude exp(-k (d - r) / 2) from the room's table of exp(-k d / 2), silent before the onset.
        level *= np.exp(0.5 * rate * distance)
        arrival = distance + opening.delay_distance
        first, onset_end = np.searchsorted(_TRAVELLED, [arrival, arrival + _STREAM_ONSET])
        start = zlib.crc32(repr((key, door.id)).encode()) % RIR_LENGTH
        noise = self._band_noise[:, 0, start + first : start + RIR_LENGTH]
        pressure = np.zeros(RIR_LENGTH, dtype=np.float32)
        pressure[first:] = level.astype(np.float32) @ (noise * _band_decay(0.5 * rate)[:, first:])
        rising = (_TRAVELLED[first:onset_end] - distance - opening.delay_distance) / _STREAM_ONSET
        pressure[first:onset_end] *= np.sin(np.pi / 2 * rising)
        return aim / max(distance, 1e-9), pressure

    def _propagations(self, items: Sequence[tuple[tuple, np.ndarray, int]]) -> list[tuple]:
        """Arrivals from a source to a node's ears, the rendered late tail and the openings' streams (direction,
        rfft), for each (path key, source, source room) of ``items``: shared by the four headings, LRU-cached.

        Only the binaural rendering of the arrivals and streams depends on the heading, so a turn in
        place reuses the geometry and the diffuse tail. The streams of the paths not cached are transformed
        in one FFT (a row's transform does not depend on the others), each row then copied out so that the
        LRU keeps the spectra one by one, not whole batches.
        """
        found: dict[tuple, tuple] = {}
        fresh: dict[tuple, tuple] = {}
        for path_key, source, source_room in items:
            if path_key in found or path_key in fresh:
                continue
            if path_key in self._paths:
                self._paths.move_to_end(path_key)
                found[path_key] = self._paths[path_key]
            else:
                fresh[path_key] = self._propagated(source, source_room, path_key)
        pressures = [pressure for _, _, streams in fresh.values() for _, pressure in streams]
        spectra = iter(scipy.fft.rfft(np.stack(pressures)) if pressures else ())  # complex64: pressures are float32
        for path_key, (arrivals, tail, streams) in fresh.items():
            found[path_key] = self._paths[path_key] = (arrivals, tail,
                                                       [(aim, next(spectra).copy()) for aim, _ in streams])
            if len(self._paths) > RIR_CACHE_SIZE:
                self._paths.popitem(last=False)
        return [found[path_key] for path_key, _, _ in items]

    def _propagated(self, source: np.ndarray, source_room: int, path_key: tuple) -> tuple:
        """A path of :meth:`_propagations` newly computed, its streams' pressures not yet transformed."""
        receiver = self.scene.node_positions[path_key[-1]] + np.array([0.0, 0.0, EAR_HEIGHT])
        listener = int(self.scene.node_room[path_key[-1]])
        room = self.rooms[self._room_index[listener]]
        emitters = self._emitters(source, source_room, receiver, listener)
        arrivals = [self._arrivals(emitter, receiver, room) for emitter in emitters]
        tail = None
        if arrivals:  # the diffuse tail does not depend on where the head faces: it serves the four headings
            envelope = self._tail_envelope(emitters, [a[3] for a in arrivals], [a[4] for a in arrivals], room)
            tail = self._tail(envelope, path_key)
        streams = [self._opening_stream(emitter.opening, receiver, path_key) for emitter in emitters
                   if emitter.opening is not None]
        return arrivals, tail, streams

    def rir(self, source_xyz: object, node: int, heading: int) -> np.ndarray:
        """Binaural RIR (2, RIR_LENGTH) float32 at 16 kHz, left ear in row 0; read-only, LRU-cached.

        ``source_xyz`` is the emitting point in metres (rounded to 1 mm); the ears are ``EAR_HEIGHT``
        above ``node``, facing ``heading`` (0 +x, 1 +y, 2 -x, 3 -y).
        """
        return self.rirs([(source_xyz, node, heading)])[0]

    def rirs(self, requests: Sequence[tuple[object, int, int]]) -> list[np.ndarray]:
        """:meth:`rir` for each (source_xyz, node, heading) of ``requests``; those not cached are rendered
        together, the binaural part of all of them in a few array operations."""
        keyed = []
        for source_xyz, node, heading in requests:
            source, source_room, node, heading = self._checked(source_xyz, node, heading)
            keyed.append(((*np.round(source * 1000).astype(int).tolist(), node, heading), source, source_room))
        found: dict[tuple, np.ndarray | None] = {}
        missing = []
        for key, source, source_room in keyed:
            if key in found:
                continue
            found[key] = self._recent.get(key)
            if found[key] is None:
                missing.append((key, source, source_room))
            else:
                self._recent.move_to_end(key)
        for (key, _, _), response in zip(missing, self._render(missing), strict=True):
            found[key] = self._recent[key] = response
            if len(self._recent) > RIR_CACHE_SIZE:
                self._recent.popitem(last=False)
        return [found[key] for key, _, _ in keyed]

    def _render(self, missing: list[tuple[tuple, np.ndarray, int]]) -> list[np.ndarray]:
        """Read-only RIRs for (key, source, source room) items: the early arrivals and the openings' streams
        through the head of every item at once, plus each item's diffuse tail."""
        paths = self._propagations([(key[:-1], source, source_room) for key, source, source_room in missing])
        headings = np.array([key[-1] for key, _, _ in missing], dtype=int)
        responses = early_responses([self._audible(arrivals) for arrivals, _, _ in paths], headings, RIR_LENGTH)
        for response, (arrivals, tail, _) in zip(responses, paths, strict=True):
            if arrivals:
                response += tail
        owners = np.array([item for item, (_, _, streams) in enumerate(paths) for _ in streams], dtype=int)
        if len(owners):
            directions, spectra = (np.stack(column) for column in zip(*(s for p in paths for s in p[2]), strict=True))
            filtered = direction_filters(directions, headings[owners], RIR_LENGTH)
            filtered *= spectra[:, None]
            heard, firsts, counts = np.unique(owners, return_index=True, return_counts=True)
            sums = filtered[firsts]
            for rank in range(1, counts.max()):  # each RIR's further streams, added in order
                more = counts > rank
                sums[more] += filtered[firsts[more] + rank]
            responses[heard] += scipy.fft.irfft(sums, n=RIR_LENGTH, axis=-1)
        rendered = [response.copy() for response in responses]  # own memory: the LRU keeps them one by one
        for response in rendered:
            response.flags.writeable = False
        return rendered

    @staticmethod
    def _audible(arrivals: list[tuple]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The early arrivals of all emitters (directions, delays, amplitudes) that end inside the RIR."""
        if not arrivals:
            return np.zeros((0, 3)), np.zeros(0), np.zeros(0)
        columns = list(zip(*arrivals, strict=True))
        directions, delays, amplitude = (np.concatenate(column) for column in columns[:3])
        audible = delays < (RIR_LENGTH - EARLY_MARGIN) / SAMPLE_RATE
        return directions[audible], delays[audible], amplitude[audible]


_BY_SCENE: OrderedDict[str, SceneAcoustics] = OrderedDict()
_SCENES_KEPT = 4


def binaural_rir(scene: Scene, source_xyz: object, receiver_node: int, heading: int) -> np.ndarray:
    """Binaural RIR (2, RIR_LENGTH) float32, left ear first, at ``receiver_node`` facing ``heading``.

    Keeps one :class:`SceneAcoustics` per scene id (for the last few scenes) in memory.
    """
    acoustics = _BY_SCENE.get(scene.scene_id)
    if acoustics is None or acoustics.scene is not scene:
        acoustics = _BY_SCENE[scene.scene_id] = SceneAcoustics(scene)
        if len(_BY_SCENE) > _SCENES_KEPT:
            _BY_SCENE.popitem(last=False)
    _BY_SCENE.move_to_end(scene.scene_id)
    return acoustics.rir(source_xyz, receiver_node, heading)
