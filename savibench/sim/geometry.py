"""Triangle meshes of a home: floors, ceilings, walls with doorway openings, and the objects.

Each wall is built as two half-thickness slabs, one coloured for each room it faces, so a room's
wall colour is what the camera sees from inside it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import trimesh

from savibench.sim.layout import FloorPlan
from savibench.sim.objects import CEILING_COLOUR, DOOR_FRAME_COLOUR, object_mesh, room_colours
from savibench.sim.types import WALL_THICKNESS

if TYPE_CHECKING:
    from savibench.sim.placement import Placement


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float], colour: np.ndarray) -> trimesh.Trimesh:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    mesh = trimesh.creation.box(extents=hi - lo)
    mesh.apply_translation((lo + hi) / 2)
    mesh.visual.face_colors = np.tile(colour, (len(mesh.faces), 1))
    return mesh


def _wall_runs(plan: FloorPlan) -> list[tuple[int, float, float, float, int]]:
    """Maximal straight wall pieces as (axis, line, start, end, room_id_on_the_lower_or_upper_side).

    Returns pieces per side: for a wall on line y = c between cells j = c-1 (below) and c (above), a
    piece for the room below carries side = -1 and the room above side = +1 (encoded in the tuple's last
    slot as ``room * 2 + (side > 0)``).
    """
    cr = plan.cell_room
    w, h = cr.shape
    opened = set()
    for door in plan.doorways:
        for ex, ey in door.edge_centres:
            opened.add((door.axis, float(ex if door.axis == 1 else ey), float(np.floor(ey if door.axis == 1 else ex))))
    units: dict[tuple[int, float, int], list[int]] = {}
    for axis in (0, 1):
        lines = range(h + 1) if axis == 0 else range(w + 1)
        span = w if axis == 0 else h
        for line in lines:
            for t in range(span):
                if axis == 0:
                    below = cr[t, line - 1] if line > 0 else -1
                    above = cr[t, line] if line < h else -1
                else:
                    below = cr[line - 1, t] if line > 0 else -1
                    above = cr[line, t] if line < w else -1
                if below == above or (axis, float(line), float(t)) in opened:
                    continue
                for room, side in ((below, 0), (above, 1)):
                    if room >= 0:
                        units.setdefault((axis, float(line), int(room) * 2 + side), []).append(t)
    runs = []
    for (axis, line, code), ts in sorted(units.items()):
        ts = sorted(ts)
        start = prev = ts[0]
        for t in ts[1:] + [None]:
            if t is not None and t == prev + 1:
                prev = t
                continue
            runs.append((axis, line, float(start), float(prev + 1), code))
            if t is not None:
                start = prev = t
    return runs


def wall_boxes(plan: FloorPlan) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """The solid boxes of a plan's walls as (lo (3,), hi (3,), room id or -1), lintels over doorways included.

    Each wall half-slab carries the room it faces (its colour); a lintel carries -1. Wide openings reach
    the ceiling and so have no lintel.
    """
    half = WALL_THICKNESS / 2
    boxes = []
    for axis, line, start, end, code in _wall_runs(plan):
        room, side = divmod(code, 2)
        lo_off, hi_off = (0.0, half) if side == 1 else (-half, 0.0)
        if axis == 0:
            lo, hi = (start - half, line + lo_off, 0.0), (end + half, line + hi_off, plan.height)
        else:
            lo, hi = (line + lo_off, start - half, 0.0), (line + hi_off, end + half, plan.height)
        boxes.append((np.array(lo), np.array(hi), room))
    for door in plan.doorways:
        if door.height >= plan.height:
            continue
        (ax, ay), (bx, by) = door.endpoints
        lo = (min(ax, bx) - half * (door.axis == 1), min(ay, by) - half * (door.axis == 0), door.height)
        hi = (max(ax, bx) + half * (door.axis == 1), max(ay, by) + half * (door.axis == 0), plan.height)
        boxes.append((np.array(lo), np.array(hi), -1))
    return boxes


def architecture_mesh(plan: FloorPlan, rng: np.random.Generator) -> trimesh.Trimesh:
    """Floors, ceilings and walls (with doorway lintels) of a floor plan, coloured by room type."""
    colours = {room.id: room_colours(room.type, rng) for room in plan.rooms}
    parts = []
    for room in plan.rooms:
        x0, y0, x1, y1 = room.bounds
        parts.append(_box((x0, y0, -0.05), (x1, y1, 0.0), colours[room.id][0]))
        parts.append(_box((x0, y0, plan.height), (x1, y1, plan.height + 0.05), CEILING_COLOUR))
    for lo, hi, room in wall_boxes(plan):
        parts.append(_box(lo, hi, colours[room][1] if room >= 0 else DOOR_FRAME_COLOUR))
    return trimesh.util.concatenate(parts)


def placed_object_mesh(p: Placement, rng: np.random.Generator) -> trimesh.Trimesh:
    """The mesh of one placed object, rotated and moved to its footprint."""
    mesh = object_mesh(p.category, p.size, rng)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(p.rotation * np.pi / 2, (0, 0, 1)))
    x0, y0, x1, y1 = p.footprint
    mesh.apply_translation(((x0 + x1) / 2, (y0 + y1) / 2, p.base))
    return mesh
