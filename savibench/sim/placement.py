"""Placing object instances in rooms by room-type priors, without cutting the home apart.

Objects stand with their back against a wall (or free in the room for tables and gym equipment).
A placement is kept only if the agent can still reach every free cell of the home and the new object
and every object near it keep a view point that sees them (:mod:`savibench.sim.visibility`); a rejected
candidate is tried elsewhere in the room (moved), and after its attempts run out it is dropped. Every
room first gets the objects its type requires (:data:`~savibench.sim.semantics.REQUIRED_OBJECTS`), with
more attempts. Placement order and attempts come from the scene's rng, so the same seed always gives
the same furniture.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from savibench.sim import navgrid
from savibench.sim.geometry import wall_boxes
from savibench.sim.layout import FloorPlan
from savibench.sim.objects import WALL_MOUNTED, mount_height, object_size
from savibench.sim.presets import ScenePreset
from savibench.sim.semantics import REQUIRED_OBJECTS, ROOM_PRIORS
from savibench.sim.types import Room
from savibench.sim.visibility import object_box, visible_nodes

FREE_STANDING = {"table": 0.6, "gym_equipment": 0.5, "stool": 0.5, "chair": 0.4, "plant": 0.2}
_ATTEMPTS = 12
_REQUIRED_ATTEMPTS = 60  # for the first instance of a category the room type requires
_GAP = 0.05  # m between footprints


@dataclass(frozen=True)
class Placement:
    """One object instance as placed: category, room, footprint, rotation (quarter turns), sizes."""

    category: str
    room: int
    footprint: tuple[float, float, float, float]
    rotation: int  # k quarter turns counter-clockwise; k = 0 puts the object's back towards +y
    size: tuple[float, float, float]  # local (size_x, size_y, height)
    base: float  # z of the object's bottom

    @property
    def box(self) -> np.ndarray:
        """(6,) its axis-aligned box (x0, y0, z0, x1, y1, z1)."""
        return object_box(self.footprint, self.base, self.size[2])


def _overlaps(rect: np.ndarray, others: np.ndarray, gap: float = _GAP) -> bool:
    if len(others) == 0:
        return False
    return bool(((rect[2] + gap > others[:, 0]) & (rect[0] - gap < others[:, 2])
                 & (rect[3] + gap > others[:, 1]) & (rect[1] - gap < others[:, 3])).any())


def _door_cells(plan: FloorPlan) -> np.ndarray:
    """Unit squares of the cells on both sides of every doorway: kept clear of furniture."""
    squares = []
    for a, b, c, d in navgrid.door_edges(plan.doorways):
        squares += [(a, b, a + 1, b + 1), (c, d, c + 1, d + 1)]
    return np.array(sorted(set(squares)), dtype=float).reshape(-1, 4)


def _candidate(room: Room, category: str, rng: np.random.Generator) -> Placement:
    size = object_size(category, rng)
    x0, y0, x1, y1 = room.interior
    against_wall = category in WALL_MOUNTED or rng.random() >= FREE_STANDING.get(category, 0.0)
    k = int(rng.integers(4))
    ex, ey = (size[0], size[1]) if k % 2 == 0 else (size[1], size[0])
    if against_wall:
        # k = 0: back to the north wall (+y), 1: west (-x), 2: south (-y), 3: east (+x)
        along_x = rng.uniform(x0 + ex / 2, max(x0 + ex / 2, x1 - ex / 2))
        along_y = rng.uniform(y0 + ey / 2, max(y0 + ey / 2, y1 - ey / 2))
        cx, cy = {0: (along_x, y1 - ey / 2 - 0.01), 1: (x0 + ex / 2 + 0.01, along_y),
                  2: (along_x, y0 + ey / 2 + 0.01), 3: (x1 - ex / 2 - 0.01, along_y)}[k]
    else:
        cx = rng.uniform(x0 + ex / 2 + 0.5, max(x0 + ex / 2 + 0.5, x1 - ex / 2 - 0.5))
        cy = rng.uniform(y0 + ey / 2 + 0.5, max(y0 + ey / 2 + 0.5, y1 - ey / 2 - 0.5))
    footprint = tuple(float(np.round(v, 4)) for v in (cx - ex / 2, cy - ey / 2, cx + ex / 2, cy + ey / 2))
    return Placement(category, room.id, footprint, k, size, mount_height(category))


def _fits(p: Placement, room: Room, floor_rects: np.ndarray, wall_rects: np.ndarray,
          door_cells: np.ndarray) -> bool:
    rect = np.array(p.footprint)
    x0, y0, x1, y1 = room.interior
    inside = rect[0] >= x0 - 1e-6 and rect[1] >= y0 - 1e-6 and rect[2] <= x1 + 1e-6 and rect[3] <= y1 + 1e-6
    if not inside:
        return False
    if _overlaps(rect, door_cells, gap=0.0):
        return False  # furniture blocks a doorway; a picture or towel there hangs across its opening
    if p.category in WALL_MOUNTED:
        return not _overlaps(rect, wall_rects)
    return not _overlaps(rect, floor_rects)


def _navigable_cells(plan: FloorPlan, walls: np.ndarray, obstacles: np.ndarray) -> np.ndarray | None:
    """Node positions (M, 3) if every free cell is in one component and every room keeps a cell, else None."""
    cells, forward = navgrid.cell_graph(plan.cell_room, walls, obstacles)
    if len(cells) == 0 or navgrid.components(forward).max() != 0:
        return None
    rooms_with_cells = np.unique(plan.cell_room[cells[:, 0], cells[:, 1]])
    if len(rooms_with_cells) != len(plan.rooms):
        return None
    return np.column_stack([cells + 0.5, np.zeros(len(cells))])


def _all_seen(nodes: np.ndarray, boxes: np.ndarray, structure: np.ndarray, new: np.ndarray) -> bool:
    """Whether the new box and every box near it (the others cannot change) keep a node that sees them."""
    everything = np.vstack([boxes, new[None]])
    margin = navgrid.VIEW_RADIUS + 1.0
    near = np.nonzero((everything[:, 0] <= new[3] + margin) & (everything[:, 3] >= new[0] - margin)
                      & (everything[:, 1] <= new[4] + margin) & (everything[:, 4] >= new[1] - margin))[0]
    for k in near[::-1]:  # the new box first
        occluders = np.vstack([structure, np.delete(everything, k, axis=0)])
        if len(visible_nodes(nodes, everything[k], occluders)) == 0:
            return False
    return True


def seen_view_points(plan: FloorPlan, placements: list[Placement], node_positions: np.ndarray) -> list[np.ndarray]:
    """Per placement, the indices of the nodes that are its view points (see :mod:`savibench.sim.visibility`)."""
    structure = _structure_boxes(plan)
    boxes = np.array([p.box for p in placements], dtype=float).reshape(-1, 6)
    return [visible_nodes(node_positions, boxes[k], np.vstack([structure, np.delete(boxes, k, axis=0)]))
            for k in range(len(placements))]


def _structure_boxes(plan: FloorPlan) -> np.ndarray:
    return np.array([np.concatenate([lo, hi]) for lo, hi, _ in wall_boxes(plan)], dtype=float).reshape(-1, 6)


def _room_wishlist(room: Room, preset: ScenePreset, rng: np.random.Generator) -> list[tuple[str, int]]:
    """(category, attempts) for every instance to place in ``room``: required categories first."""
    area = (room.bounds[2] - room.bounds[0]) * (room.bounds[3] - room.bounds[1])
    required = REQUIRED_OBJECTS.get(room.type, ())
    priors = sorted(ROOM_PRIORS[room.type], key=lambda prior: prior[0] not in required)
    wishes = []
    for category, mean in priors:
        count = int(rng.poisson(mean * preset.instance_scale * float(np.clip(area / 16, 0.7, 2.0))))
        if category in required:
            wishes.append((category, _REQUIRED_ATTEMPTS))
            count -= 1
        wishes += [(category, _ATTEMPTS)] * max(count, 0)
    return wishes


def place_objects(plan: FloorPlan, preset: ScenePreset, rng: np.random.Generator) -> list[Placement]:
    """Place object instances in every room of ``plan`` according to the room-type priors."""
    walls = navgrid.wall_graph(plan.cell_room, navgrid.door_edges(plan.doorways))
    structure = _structure_boxes(plan)
    door_cells = _door_cells(plan)
    placed: list[Placement] = []
    floor_rects = np.zeros((0, 4))
    wall_rects = np.zeros((0, 4))
    boxes = np.zeros((0, 6))
    for room in plan.rooms:
        for category, attempts in _room_wishlist(room, preset, rng):
            for _attempt in range(attempts):
                p = _candidate(room, category, rng)
                if not _fits(p, room, floor_rects, wall_rects, door_cells):
                    continue
                rect = np.array([p.footprint])
                obstacles = floor_rects if p.category in WALL_MOUNTED else np.vstack([floor_rects, rect])
                nodes = _navigable_cells(plan, walls, obstacles)
                if nodes is None or not _all_seen(nodes, boxes, structure, p.box):
                    continue
                placed.append(p)
                boxes = np.vstack([boxes, p.box[None]])
                if p.category in WALL_MOUNTED:
                    wall_rects = np.vstack([wall_rects, rect])
                else:
                    floor_rects = np.vstack([floor_rects, rect])
                break
    return placed


def missing_required(plan: FloorPlan, placements: list[Placement]) -> list[str]:
    """'category in room-type N' for every object a room's type requires that the placements lack."""
    held = {(p.room, p.category) for p in placements}
    return [f"{category} in {room.type} {room.id}" for room in plan.rooms
            for category in REQUIRED_OBJECTS.get(room.type, ()) if (room.id, category) not in held]


def obstacle_rects(placements: list[Placement]) -> np.ndarray:
    """(K, 4) footprints of the floor-standing objects (wall-mounted ones do not block walking)."""
    rects = [p.footprint for p in placements if p.category not in WALL_MOUNTED]
    return np.array(rects, dtype=float).reshape(-1, 4)
