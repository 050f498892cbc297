"""Floor plans: rectangular rooms on the 1 m grid, typed by purpose, joined by 1 m doorways.

A home is a W x H block of 1 m cells. It is cut by 2 m hallways and then split recursively (a
binary space partition on integer lines) into rooms; every wall therefore lies on an integer line
and every doorway is one cell edge wide, so the nodes on either side of a doorway are joined by a
straight grid edge through its centre. Doorways form a random spanning tree over adjacent rooms
(so every room is reachable) plus a few extra loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from savibench.sim.presets import ScenePreset
from savibench.sim.types import Doorway, Room

Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 on integer wall lines


@dataclass(frozen=True)
class FloorPlan:
    """Rooms, doorways and the room id of every 1 m cell (``cell_room[i, j]`` for cell x=i, y=j)."""

    rooms: tuple[Room, ...]
    doorways: tuple[Doorway, ...]
    cell_room: np.ndarray  # (W, H) int
    height: float


def _split_rect(rect: Rect, axis: int, at: int) -> tuple[Rect, Rect]:
    x0, y0, x1, y1 = rect
    if axis == 0:
        return (x0, y0, at, y1), (at, y0, x1, y1)
    return (x0, y0, x1, at), (x0, at, x1, y1)


def _partition(rect: Rect, preset: ScenePreset, rng: np.random.Generator) -> list[Rect]:
    """Recursively split ``rect`` into rooms no larger than the preset allows."""
    x0, y0, x1, y1 = rect
    w, h = x1 - x0, y1 - y0
    m = preset.min_room_side
    can_split = [axis for axis, side in ((0, w), (1, h)) if side >= 2 * m]
    big = w * h > preset.max_room_area
    if not can_split or (not big and rng.random() < 0.6):
        return [rect]
    axis = 0 if (w >= h and 0 in can_split) or 1 not in can_split else 1
    lo, side = (x0, w) if axis == 0 else (y0, h)
    at = lo + int(rng.integers(m, side - m + 1))
    a, b = _split_rect(rect, axis, at)
    return _partition(a, preset, rng) + _partition(b, preset, rng)


def _carve_corridors(rect: Rect, count: int, rng: np.random.Generator) -> tuple[list[Rect], list[Rect]]:
    """Cut ``count`` 2 m hallways through the home; returns (hallways, remaining blocks)."""
    hallways: list[Rect] = []
    blocks = [rect]
    for _ in range(count):
        blocks.sort(key=lambda r: (r[2] - r[0]) * (r[3] - r[1]), reverse=True)
        x0, y0, x1, y1 = blocks.pop(0)
        axis = 1 if (x1 - x0) >= (y1 - y0) else 0  # hallway runs along the block's long side
        lo, hi = (y0, y1) if axis == 1 else (x0, x1)
        if hi - lo < 8:
            blocks.append((x0, y0, x1, y1))
            break
        at = lo + int(rng.integers(3, hi - lo - 4))
        first, rest = _split_rect((x0, y0, x1, y1), axis, at)
        hall, second = _split_rect(rest, axis, at + 2)
        hallways.append(hall)
        blocks += [first, second]
    return hallways, blocks


_SMALL_ROOM_TYPES = ("bathroom", "laundry", "office", "bathroom", "laundry")
_OTHER_ROOM_TYPES = ("bedroom", "bedroom", "bedroom", "bathroom", "dining_room", "office", "gym",
                     "living_room")  # fmt: skip


def _assign_types(rects: list[Rect], rng: np.random.Generator) -> list[str]:
    """Largest room is the living room; then one kitchen, bedroom and bathroom; the rest by prior."""
    areas = np.array([(r[2] - r[0]) * (r[3] - r[1]) for r in rects])
    order = np.argsort(-areas, kind="stable")
    types = [""] * len(rects)
    required = ["living_room", "kitchen", "bedroom"]
    for rank, i in enumerate(order):
        if rank < len(required):
            types[i] = required[rank]
    smallest = [i for i in order[::-1] if not types[i]]
    if smallest:
        types[smallest[0]] = "bathroom"
    for i in order:
        if types[i]:
            continue
        pool = _SMALL_ROOM_TYPES if areas[i] <= 9 else _OTHER_ROOM_TYPES
        types[i] = pool[int(rng.integers(len(pool)))]
    return types


def _shared_edges(cell_room: np.ndarray) -> dict[tuple[int, int], list[tuple[float, float, int]]]:
    """For each pair of adjacent rooms, the unit wall edges between them as (cx, cy, axis)."""
    shared: dict[tuple[int, int], list[tuple[float, float, int]]] = {}
    w, h = cell_room.shape
    for i in range(w):
        for j in range(h):
            a = cell_room[i, j]
            if i + 1 < w and cell_room[i + 1, j] != a:  # wall on line x = i + 1, runs along y
                key = tuple(sorted((int(a), int(cell_room[i + 1, j]))))
                shared.setdefault(key, []).append((i + 1.0, j + 0.5, 1))
            if j + 1 < h and cell_room[i, j + 1] != a:  # wall on line y = j + 1, runs along x
                key = tuple(sorted((int(a), int(cell_room[i, j + 1]))))
                shared.setdefault(key, []).append((i + 0.5, j + 1.0, 0))
    return shared


def _pick_door_edge(edges: list[tuple[float, float, int]], rng: np.random.Generator):
    """A door position along a shared wall, away from its corners where the wall is long enough."""
    edges = sorted(edges)
    inner = edges[1:-1] if len(edges) >= 3 else edges
    return inner[int(rng.integers(len(inner)))]


def _place_doorways(rooms: list[Room], cell_room: np.ndarray, preset: ScenePreset,
                    rng: np.random.Generator) -> list[Doorway]:
    """A random spanning tree of doorways over adjacent rooms, plus extra loops.

    Bathrooms are leaves where the plan allows (one doorway, from a room that is not a bathroom), so
    nobody walks through a bathroom to reach the rest of the home; hallways are joined first.
    """
    shared = _shared_edges(cell_room)
    pairs = sorted(shared)
    rng.shuffle(pairs)
    pairs = sorted(pairs, key=lambda p: -int(any(rooms[r].type == "hallway" for r in p)))
    parent = list(range(len(rooms)))

    def find(r: int) -> int:
        while parent[r] != r:
            parent[r] = parent[parent[r]]
            r = parent[r]
        return r

    def bathrooms(pair) -> int:
        return sum(rooms[r].type == "bathroom" for r in pair)

    chosen, has_door = [], set()
    for wanted in (0, 1, 2):  # first the home without bathrooms, then one door per bathroom, then the rest
        for pair in pairs:
            if bathrooms(pair) != wanted or (wanted == 1 and any(r in has_door for r in pair
                                                                  if rooms[r].type == "bathroom")):
                continue
            ra, rb = find(pair[0]), find(pair[1])
            if ra != rb:
                parent[ra] = rb
                chosen.append(pair)
                has_door.update(pair)
            elif wanted == 0 and rng.random() < preset.extra_door_probability:
                chosen.append(pair)
    doorways = []
    for pair in sorted(chosen):
        cx, cy, axis = _pick_door_edge(shared[pair], rng)
        doorways.append(Doorway(id=len(doorways), rooms=pair, center=(cx, cy), axis=axis))
    return doorways


def generate_floor_plan(preset: ScenePreset, rng: np.random.Generator) -> FloorPlan:
    """Generate a home's rooms and doorways for ``preset`` from ``rng``."""
    width = int(rng.integers(preset.width[0], preset.width[1] + 1))
    depth = int(rng.integers(preset.depth[0], preset.depth[1] + 1))
    hallways, blocks = _carve_corridors((0, 0, width, depth), preset.corridors, rng)
    rects = [r for block in blocks for r in _partition(block, preset, rng)]
    types = _assign_types(rects, rng) + ["hallway"] * len(hallways)
    rects += hallways
    height = float(np.round(rng.uniform(2.6, 3.0), 2))
    rooms = [Room(id=k, type=t, bounds=r, height=height, absorption=float(np.round(rng.uniform(0.1, 0.35), 3)))
             for k, (r, t) in enumerate(zip(rects, types, strict=True))]
    cell_room = np.full((width, depth), -1, dtype=np.int32)
    for room in rooms:
        x0, y0, x1, y1 = room.bounds
        cell_room[x0:x1, y0:y1] = room.id
    doorways = _place_doorways(rooms, cell_room, preset, rng)
    return FloorPlan(rooms=tuple(rooms), doorways=tuple(doorways), cell_room=cell_room, height=height)


def floor_plan_from_rooms(rooms: list[tuple[str, Rect]], doors: list[tuple[float, float]],
                          height: float = 2.7, absorption: float = 0.2) -> FloorPlan:
    """A hand-built floor plan: rooms as (type, (x0, y0, x1, y1)) tiling a block, doors by centre.

    A door centre lies on a shared wall line at a cell's middle, e.g. (4.0, 1.5) on the wall x = 4.
    """
    built = [Room(id=k, type=t, bounds=tuple(int(v) for v in r), height=height, absorption=absorption)
             for k, (t, r) in enumerate(rooms)]
    width = max(r.bounds[2] for r in built)
    depth = max(r.bounds[3] for r in built)
    cell_room = np.full((width, depth), -1, dtype=np.int32)
    for room in built:
        x0, y0, x1, y1 = room.bounds
        cell_room[x0:x1, y0:y1] = room.id
    doorways = []
    for cx, cy in doors:
        axis = 1 if float(cx).is_integer() else 0
        if axis == 1:
            pair = (int(cell_room[int(cx) - 1, int(cy)]), int(cell_room[int(cx), int(cy)]))
        else:
            pair = (int(cell_room[int(cx), int(cy) - 1]), int(cell_room[int(cx), int(cy)]))
        doorways.append(Doorway(id=len(doorways), rooms=tuple(sorted(pair)), center=(float(cx), float(cy)), axis=axis))
    return FloorPlan(rooms=tuple(built), doorways=tuple(doorways), cell_room=cell_room, height=height)
