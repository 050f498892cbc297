"""Small typed records that describe a built home.

Coordinates: metres, x east, y north, z up, z = 0 on the floor. The home's walls lie on integer
x and y lines; navigation nodes sit at cell centres (i + 0.5, j + 0.5). Headings are 0..3:
0 faces +x, 1 faces +y, 2 faces -x, 3 faces -y. TURN_LEFT (counter-clockwise seen from above)
takes heading h to (h + 1) % 4, TURN_RIGHT to (h - 1) % 4.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

HEADING_VECTORS = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
WALL_THICKNESS = 0.1  # m, centred on the integer wall line
EAR_HEIGHT = 1.5  # m above the floor; also the camera height
DOOR_WIDTH = 1.0  # m, one grid cell
DOOR_HEIGHT = 2.1  # m
DOOR = "door"  # a Doorway's kind: a 1 m doorway under a lintel
WIDE_OPENING = "opening"  # a Doorway's kind: a 2-4 m opening between open-plan rooms, no leaf, no lintel
ZONE_BOUNDARY = "zone"  # a Doorway's kind: no wall at all between two zones of one open-plan area


def turn_left(heading: int) -> int:
    """Heading after TURN_LEFT (counter-clockwise seen from above)."""
    return (heading + 1) % 4


def turn_right(heading: int) -> int:
    """Heading after TURN_RIGHT (clockwise seen from above)."""
    return (heading - 1) % 4


@dataclass(frozen=True)
class Room:
    """A rectangular room. ``bounds`` are its wall lines (xmin, ymin, xmax, ymax), integers."""

    id: int
    type: str
    bounds: tuple[int, int, int, int]
    height: float  # ceiling height, m
    absorption: float  # mean absorption coefficient of its surfaces (0.05-0.4), for acoustics

    @property
    def polygon(self) -> np.ndarray:
        """(4, 2) corners of the wall lines, counter-clockwise."""
        x0, y0, x1, y1 = self.bounds
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)

    @property
    def interior(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the air inside the walls."""
        h = WALL_THICKNESS / 2
        x0, y0, x1, y1 = self.bounds
        return (x0 + h, y0 + h, x1 - h, y1 - h)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point (x, y) lies within the room's wall lines."""
        x0, y0, x1, y1 = self.bounds
        return x0 <= x <= x1 and y0 <= y <= y1


def doorway_kinds(doorways: tuple[Doorway, ...] | list[Doorway]) -> dict[str, int]:
    """How many doorways of each kind (:data:`DOOR`, :data:`WIDE_OPENING`, :data:`ZONE_BOUNDARY`) a home has."""
    return {kind: sum(d.kind == kind for d in doorways) for kind in (DOOR, WIDE_OPENING, ZONE_BOUNDARY)}


def open_areas(num_rooms: int, doorways: tuple[Doorway, ...] | list[Doorway]) -> np.ndarray:
    """(num_rooms,) the open area of each room: rooms joined by zone boundaries share one (the smallest
    room id among them); a room behind doors and wide openings only is an area of its own."""
    area = np.arange(num_rooms)
    for door in sorted((d for d in doorways if d.kind == ZONE_BOUNDARY), key=lambda d: d.id):
        a, b = area[door.rooms[0]], area[door.rooms[1]]
        area[area == max(a, b)] = min(a, b)
    return area


@dataclass(frozen=True)
class Doorway:
    """An opening in the wall between two rooms: a 1 m doorway or a wide opening of whole cell edges.

    ``center`` is on the wall line; ``axis`` is 0 when the wall runs along x (a horizontal wall at
    y = center[1]) and 1 when it runs along y. The opening spans ``center ± width/2`` along the wall.
    ``kind`` is :data:`DOOR`, :data:`WIDE_OPENING` or :data:`ZONE_BOUNDARY`; a wide opening is ``width``
    cell edges wide (2-4 m) and reaches the ceiling (``height`` is the room height), so the acoustics treat
    it as a wider portal. A zone boundary spans the whole wall the two rooms share, floor to ceiling: the
    rooms are typed zones of one open area (:func:`open_areas`), and the acoustics treat it as a portal
    of that width.
    """

    id: int
    rooms: tuple[int, int]
    center: tuple[float, float]
    axis: int
    width: float = DOOR_WIDTH
    height: float = DOOR_HEIGHT
    kind: str = DOOR

    @property
    def edge_centres(self) -> np.ndarray:
        """(width, 2) centres of the unit cell edges the opening spans, along its wall line."""
        cx, cy = self.center
        along = (cx if self.axis == 0 else cy) - self.width / 2 + 0.5 + np.arange(round(self.width))
        if self.axis == 0:
            return np.column_stack([along, np.full(len(along), cy)])
        return np.column_stack([np.full(len(along), cx), along])

    @property
    def endpoints(self) -> np.ndarray:
        """(2, 2) ends of the opening on the wall line."""
        cx, cy = self.center
        half = self.width / 2
        if self.axis == 0:
            return np.array([[cx - half, cy], [cx + half, cy]])
        return np.array([[cx, cy - half], [cx, cy + half]])


@dataclass(frozen=True)
class SceneObject:
    """One placed object instance.

    ``position`` is the centre of its bounding box (x, y, z), the point a sound is emitted from;
    ``footprint`` is its axis-aligned 2-D extent (xmin, ymin, xmax, ymax); ``view_points`` are the
    reachable navigation nodes within 1 m of the footprint whose camera sees the object
    (:mod:`savibench.sim.visibility`).
    """

    id: int
    category: str
    category_index: int
    room: int
    position: tuple[float, float, float]
    footprint: tuple[float, float, float, float]
    height: float
    view_points: tuple[int, ...] = field(default=())
