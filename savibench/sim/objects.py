"""Furniture meshes and room appearance for generated homes.

Each of the 21 object categories has a composite shape (boxes, cylinders, spheres) and a palette,
both varied per instance, so categories differ by shape as well as by colour. Every object is built
in its local frame: metres, z up, bottom at z = 0, centred on x and y, its *front* facing -y. The
placer puts the back (+y) against a wall and rotates the object by multiples of 90 degrees.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import trimesh

from savibench.errors import SavibenchError, unknown
from savibench.sim.semantics import CATEGORIES, ROOM_TYPES

RGB = tuple[int, int, int]
Point = tuple[float, float, float]
Paint = str | np.ndarray  # a palette role of the category, or an RGBA colour

# (size_x, size_y, height) ranges in metres, sampled uniformly per instance. Beds, treadmills and
# clothes racks are longer along y because their short end or back stands against the wall.
_SIZE_RANGES: dict[str, tuple[tuple[float, float], ...]] = {
    "chair": ((0.42, 0.52), (0.45, 0.55), (0.82, 0.98)), "table": ((1.1, 1.6), (0.7, 0.95), (0.72, 0.78)),
    "picture": ((0.6, 1.0), (0.04, 0.06), (0.45, 0.75)), "cabinet": ((0.7, 1.0), (0.45, 0.6), (1.7, 2.0)),
    "cushion": ((0.42, 0.58), (0.42, 0.58), (0.16, 0.24)), "sofa": ((1.7, 2.0), (0.85, 0.95), (0.78, 0.9)),
    "bed": ((1.35, 1.8), (1.9, 2.0), (0.9, 1.1)), "chest_of_drawers": ((0.8, 1.0), (0.45, 0.55), (0.8, 1.0)),
    "plant": ((0.4, 0.6), (0.4, 0.6), (0.8, 1.5)), "sink": ((0.5, 0.65), (0.42, 0.52), (0.85, 0.95)),
    "toilet": ((0.36, 0.42), (0.65, 0.75), (0.75, 0.85)), "stool": ((0.35, 0.45), (0.35, 0.45), (0.65, 0.8)),
    "towel": ((0.4, 0.6), (0.07, 0.09), (0.7, 0.9)), "tv_monitor": ((0.95, 1.3), (0.35, 0.45), (1.0, 1.25)),
    "shower": ((0.8, 1.0), (0.8, 1.0), (1.95, 2.1)), "bathtub": ((1.5, 1.8), (0.7, 0.8), (0.5, 0.6)),
    "counter": ((1.2, 2.0), (0.6, 0.68), (0.88, 0.95)), "fireplace": ((1.2, 1.6), (0.4, 0.55), (1.05, 1.3)),
    "gym_equipment": ((0.7, 0.9), (1.6, 1.9), (1.3, 1.5)), "seating": ((0.75, 0.95), (0.75, 0.95), (0.95, 1.1)),
    "clothes": ((0.8, 1.0), (0.42, 0.55), (1.5, 1.75)),
}  # fmt: skip

WALL_MOUNTED: frozenset[str] = frozenset({"picture", "towel"})
_MOUNT_HEIGHTS: dict[str, float] = {"picture": 1.2, "towel": 1.0}

_WOODS: tuple[RGB, ...] = ((150, 100, 60), (100, 66, 40), (185, 145, 100))
_METAL: tuple[RGB, ...] = ((185, 188, 192),)
_WHITE: tuple[RGB, ...] = ((246, 246, 244),)

# Per category: palette role -> candidate base colours; each instance picks one and varies it.
_PALETTES: dict[str, dict[str, tuple[RGB, ...]]] = {
    "chair": {"frame": (*_WOODS, (45, 45, 48)), "seat": ((150, 40, 40), (60, 90, 130), (205, 195, 175))},
    "table": {"top": (*_WOODS, (228, 226, 220)), "legs": ((50, 50, 52), *_WOODS)},
    "picture": {"frame": ((190, 150, 60), (30, 30, 30), (120, 80, 45)),
                "sky": ((110, 170, 225), (235, 150, 95), (60, 70, 135)),
                "ground": ((70, 135, 60), (205, 175, 95), (45, 95, 130)), "sun": ((250, 220, 80), (245, 245, 235))},
    "cabinet": {"plinth": ((40, 38, 36),), "body": ((236, 236, 230), (150, 110, 70), (90, 102, 112)),
                "metal": _METAL},
    "cushion": {"fabric": ((205, 50, 50), (225, 170, 40), (40, 145, 145), (125, 60, 155))},
    "sofa": {"legs": ((60, 40, 25),), "fabric": ((120, 120, 126), (50, 65, 112), (190, 176, 150), (70, 100, 72)),
             "accent": ((225, 170, 40), (200, 80, 60), (235, 235, 225))},
    "bed": {"frame": _WOODS, "sheet": _WHITE, "pillow": ((240, 240, 250),),
            "blanket": ((70, 100, 165), (170, 80, 50), (150, 150, 162), (210, 140, 160))},
    "chest_of_drawers": {"wood": ((160, 110, 65), (120, 80, 50), (222, 216, 200)), "knob": ((200, 165, 80),)},
    "plant": {"pot": ((180, 90, 50), (235, 235, 230), (60, 60, 64)), "stem": ((90, 65, 40),),
              "leaves": ((50, 125, 50), (75, 145, 60), (35, 100, 65))},
    "sink": {"porcelain": _WHITE, "bowl": ((150, 162, 175),), "metal": _METAL},
    "toilet": {"porcelain": ((250, 250, 250),), "seat": ((250, 250, 250), (40, 40, 40), (170, 125, 80)),
               "water": ((165, 195, 215),)},
    "stool": {"seat": ((200, 40, 40), (30, 30, 30), (160, 110, 60), (235, 235, 235)), "legs": ((190, 192, 196),)},
    "towel": {"metal": _METAL, "cloth": ((60, 120, 205), (240, 240, 235), (210, 60, 60), (235, 200, 60),
                                         (90, 170, 110)), "stripe": ((250, 250, 250), (40, 60, 110))},
    "tv_monitor": {"console": (*_WOODS, (232, 232, 228)), "bezel": ((18, 18, 20),),
                   "screen": ((25, 32, 48), (20, 42, 62))},
    "shower": {"tray": _WHITE, "metal": _METAL, "glass": ((190, 226, 236),)},
    "bathtub": {"panel": ((246, 246, 244), (150, 110, 70)), "enamel": _WHITE, "inside": ((215, 228, 238),),
                "metal": _METAL},
    "counter": {"body": ((236, 236, 230), (140, 160, 130), (50, 60, 92), (150, 100, 60)),
                "top": ((60, 60, 66), (222, 216, 205), (120, 110, 100)), "metal": _METAL,
                "hob": ((18, 18, 18),), "burner": ((95, 95, 100),)},
    "fireplace": {"hearth": ((90, 88, 86),), "surround": ((160, 70, 50), (192, 186, 176), (238, 236, 230)),
                  "firebox": ((25, 20, 20),), "mantel": _WOODS, "log": ((95, 60, 35),),
                  "flame": ((255, 145, 35), (255, 190, 50))},
    "gym_equipment": {"frame": ((35, 35, 38),), "belt": ((60, 60, 62),), "grip": ((120, 120, 125),),
                      "accent": ((205, 30, 30), (40, 110, 200), (150, 200, 40))},
    "seating": {"legs": ((60, 40, 25),), "fabric": ((125, 72, 40), (205, 152, 50), (115, 30, 45), (110, 122, 60))},
    "clothes": {"rack": ((190, 192, 196), (30, 30, 30)),
                "garment": ((220, 60, 60), (60, 90, 180), (240, 240, 240), (40, 40, 40), (235, 200, 60),
                            (90, 160, 90), (200, 120, 170), (150, 110, 80))},
}  # fmt: skip

# Room type -> (floor, wall) base colours.
_ROOM_BASES: dict[str, tuple[RGB, RGB]] = {
    "bathroom": ((175, 200, 222), (232, 240, 248)),  # blue floor tiles, white wall tiles
    "bedroom": ((190, 150, 105), (215, 195, 215)),  # light wood, lilac
    "kitchen": ((160, 160, 155), (242, 228, 170)),  # grey tiles, pale yellow
    "living_room": ((145, 95, 55), (230, 212, 180)),  # warm wood, beige
    "dining_room": ((95, 60, 38), (180, 200, 170)),  # dark wood, sage
    "office": ((95, 105, 120), (210, 212, 200)),  # blue-grey carpet, light grey
    "gym": ((52, 52, 55), (200, 215, 228)),  # rubber, cool white
    "hallway": ((205, 185, 150), (245, 240, 225)),  # pale stone, cream
    "laundry": ((130, 150, 140), (195, 230, 225)),  # green vinyl, aqua
}
CEILING_COLOUR: np.ndarray = np.array([245, 245, 242, 255], dtype=np.uint8)
DOOR_FRAME_COLOUR: np.ndarray = np.array([120, 85, 55, 255], dtype=np.uint8)
CEILING_COLOUR.setflags(write=False)
DOOR_FRAME_COLOUR.setflags(write=False)


def _varied(rgb: Sequence[int], rng: np.random.Generator, spread: float) -> np.ndarray:
    """RGBA uint8 near ``rgb``: overall brightness and each channel jittered by about ``spread``."""
    scale = rng.uniform(1 - spread, 1 + spread)
    noise = rng.uniform(-80 * spread, 80 * spread, size=3)
    rgb = np.clip(np.asarray(rgb, dtype=float) * scale + noise, 0, 255)
    return np.append(np.round(rgb), 255).astype(np.uint8)


class _Assembly:
    """The coloured parts of one object instance, built in its local frame."""

    def __init__(self, category: str, size: tuple[float, float, float], rng: np.random.Generator):
        self.sx, self.sy, self.h = (float(s) for s in size)
        self.x0, self.x1 = -self.sx / 2, self.sx / 2
        self.y0, self.y1 = -self.sy / 2, self.sy / 2  # y0 is the front, y1 the back
        self.rng = rng
        self._palette = _PALETTES[category]
        self._chosen: dict[str, np.ndarray] = {}
        self._parts: list[tuple[trimesh.Trimesh, np.ndarray]] = []

    def colour(self, role: str) -> np.ndarray:
        """This instance's colour for a palette role (drawn on first use, then kept)."""
        if role not in self._chosen:
            self._chosen[role] = self.fresh(role)
        return self._chosen[role]

    def fresh(self, role: str) -> np.ndarray:
        """A new draw from a role's palette, for parts that vary within one object."""
        options = self._palette[role]
        return _varied(options[self.rng.integers(len(options))], self.rng, spread=0.1)

    def shade(self, role: str, factor: float) -> np.ndarray:
        """The role's colour lighter (factor > 1) or darker, to separate parts of one material."""
        rgb = np.clip(self.colour(role)[:3] * factor, 0, 255)
        return np.append(np.round(rgb), 255).astype(np.uint8)

    def _add(self, mesh: trimesh.Trimesh, paint: Paint) -> None:
        self._parts.append((mesh, self.colour(paint) if isinstance(paint, str) else paint))

    def box(self, lo: Point, hi: Point, paint: Paint) -> None:
        """An axis-aligned box between corners ``lo`` and ``hi``."""
        lo_arr, hi_arr = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
        centre = trimesh.transformations.translation_matrix((lo_arr + hi_arr) / 2)
        self._add(trimesh.creation.box(extents=hi_arr - lo_arr, transform=centre), paint)

    def rod(self, start: Point, end: Point, radius: float, paint: Paint, sections: int = 12) -> None:
        """A cylinder of ``radius`` along the segment from ``start`` to ``end``."""
        self._add(trimesh.creation.cylinder(radius, sections=sections, segment=[start, end]), paint)

    def disc(self, centre: tuple[float, float], z0: float, z1: float, radii: tuple[float, float],
             paint: Paint) -> None:
        """An upright elliptic cylinder from z0 to z1 with semi-axes ``radii`` in x and y."""
        mesh = trimesh.creation.cylinder(1.0, height=z1 - z0, sections=12)
        mesh.apply_scale((radii[0], radii[1], 1.0))
        mesh.apply_translation((centre[0], centre[1], (z0 + z1) / 2))
        self._add(mesh, paint)

    def blob(self, centre: Point, radii: Point, paint: Paint) -> None:
        """An ellipsoid (a coarse sphere scaled by ``radii``)."""
        mesh = trimesh.creation.icosphere(subdivisions=1)
        mesh.apply_scale(radii)
        mesh.apply_translation(centre)
        self._add(mesh, paint)

    def cone(self, centre: tuple[float, float], z0: float, height: float, radius: float, paint: Paint) -> None:
        """An upright cone with its base at z0."""
        mesh = trimesh.creation.cone(radius, height, sections=12)
        mesh.apply_translation((centre[0], centre[1], z0))
        self._add(mesh, paint)

    def corners(self, side: float, inset: float = 0.0) -> list[tuple[float, float]]:
        """Lower-left (x, y) of a side x side square in each corner of the footprint, ``inset`` in."""
        xs = (self.x0 + inset, self.x1 - inset - side)
        ys = (self.y0 + inset, self.y1 - inset - side)
        return [(x, y) for x in xs for y in ys]

    def mesh(self) -> trimesh.Trimesh:
        """All parts as one mesh with per-face colours, stretched to fill the size box exactly."""
        vertices, faces, colours, offset = [], [], [], 0
        for part, rgba in self._parts:
            vertices.append(part.vertices)
            faces.append(part.faces + offset)
            colours.append(np.tile(rgba, (len(part.faces), 1)))
            offset += len(part.vertices)
        points = np.vstack(vertices)
        lo, hi = points.min(axis=0), points.max(axis=0)
        target_size = np.array([self.sx, self.sy, self.h])
        target_lo = np.array([self.x0, self.y0, 0.0])
        points = target_lo + (points - lo) * (target_size / (hi - lo))
        return trimesh.Trimesh(points, np.vstack(faces), face_colors=np.vstack(colours), process=False)


def _chair(a: _Assembly) -> None:
    leg, seat = 0.04, a.h * a.rng.uniform(0.48, 0.53)
    for x, y in a.corners(leg):
        a.box((x, y, 0), (x + leg, y + leg, seat - 0.05), "frame")
    a.box((a.x0, a.y0, seat - 0.05), (a.x1, a.y1, seat), "seat")
    for x in (a.x0, a.x1 - leg):
        a.box((x, a.y1 - leg, seat), (x + leg, a.y1, a.h), "frame")
    backrest = seat + (a.h - seat) * a.rng.uniform(0.3, 0.55)
    a.box((a.x0 + leg, a.y1 - 0.03, backrest), (a.x1 - leg, a.y1, a.h), "frame")


def _table(a: _Assembly) -> None:
    leg, inset = 0.06, a.rng.uniform(0.04, 0.12)
    underside = a.h - a.rng.uniform(0.03, 0.06)
    a.box((a.x0, a.y0, underside), (a.x1, a.y1, a.h), "top")
    for x, y in a.corners(leg, inset):
        a.box((x, y, 0), (x + leg, y + leg, underside), "legs")
    a.box((a.x0 + inset, a.y0 + inset, underside - 0.08), (a.x1 - inset, a.y1 - inset, underside), "legs")


def _picture(a: _Assembly) -> None:
    rim, canvas = 0.07 * min(a.sx, a.h), a.y0 + 0.012  # the canvas is recessed behind the frame
    horizon = a.h * a.rng.uniform(0.35, 0.55)
    a.box((a.x0 + rim, canvas, rim), (a.x1 - rim, a.y1, horizon), "ground")
    a.box((a.x0 + rim, canvas, horizon), (a.x1 - rim, a.y1, a.h - rim), "sky")
    radius = a.h * a.rng.uniform(0.06, 0.1)
    sun_x = a.rng.uniform(a.x0 + rim + radius, a.x1 - rim - radius)
    sun_z = a.rng.uniform(horizon + radius, a.h - rim - radius)
    a.rod((sun_x, canvas - 0.004, sun_z), (sun_x, canvas, sun_z), radius, "sun")
    a.box((a.x0, a.y0, 0), (a.x1, a.y1, rim), "frame")
    a.box((a.x0, a.y0, a.h - rim), (a.x1, a.y1, a.h), "frame")
    for x in (a.x0, a.x1 - rim):
        a.box((x, a.y0, rim), (x + rim, a.y1, a.h - rim), "frame")


def _cabinet(a: _Assembly) -> None:
    plinth, cornice, door = 0.08, 0.04, 0.02
    a.box((a.x0 + 0.03, a.y0 + 0.05, 0), (a.x1 - 0.03, a.y1, plinth), "plinth")
    a.box((a.x0, a.y0 + door, plinth), (a.x1, a.y1, a.h - cornice), "body")
    a.box((a.x0, a.y0, a.h - cornice), (a.x1, a.y1, a.h), "body")
    edges = np.linspace(a.x0 + 0.02, a.x1 - 0.02, (2 if a.sx > 0.75 else 1) + 1)
    panel = a.shade("body", 1.08)
    for i, (left, right) in enumerate(zip(edges[:-1], edges[1:], strict=True)):
        a.box((left + 0.005, a.y0 + 0.005, plinth + 0.02), (right - 0.005, a.y0 + door, a.h - cornice - 0.02), panel)
        handle = right - 0.05 if i == 0 else left + 0.03
        a.box((handle, a.y0, a.h * 0.45), (handle + 0.02, a.y0 + 0.005, a.h * 0.6), "metal")


def _cushion(a: _Assembly) -> None:
    if a.rng.random() < 0.5:  # square cushion: a firm core under a puffy cover
        a.box((a.x0 + 0.03, a.y0 + 0.03, 0.15 * a.h), (a.x1 - 0.03, a.y1 - 0.03, 0.85 * a.h), "fabric")
        a.blob((0, 0, 0.48 * a.h), (a.sx / 2, a.sy / 2, 0.48 * a.h), "fabric")
    else:  # round pouf with a domed top
        a.disc((0, 0), 0, 0.8 * a.h, (a.sx / 2, a.sy / 2), "fabric")
        a.blob((0, 0, 0.8 * a.h), (a.sx / 2 - 0.02, a.sy / 2 - 0.02, 0.15 * a.h), a.shade("fabric", 1.1))
    a.disc((0, 0), 0.9 * a.h, a.h, (0.035, 0.035), a.shade("fabric", 0.6))


def _sofa(a: _Assembly) -> None:
    leg, arm, back = 0.08, a.rng.uniform(0.15, 0.22), a.rng.uniform(0.18, 0.25)
    seat = 0.5 * a.h
    for x, y in a.corners(0.05, 0.05):
        a.box((x, y, 0), (x + 0.05, y + 0.05, leg), "legs")
    a.box((a.x0, a.y0, leg), (a.x1, a.y1, seat - 0.12), a.shade("fabric", 0.85))
    edges = np.linspace(a.x0 + arm, a.x1 - arm, (3 if a.sx > 1.85 else 2) + 1)
    for left, right in zip(edges[:-1], edges[1:], strict=True):
        a.box((left + 0.005, a.y0, seat - 0.12), (right - 0.005, a.y1 - back, seat), "fabric")
    a.box((a.x0 + arm, a.y1 - back, seat - 0.12), (a.x1 - arm, a.y1, a.h), a.shade("fabric", 0.95))
    for x in (a.x0, a.x1 - arm):
        a.box((x, a.y0, leg), (x + arm, a.y1, 0.72 * a.h), a.shade("fabric", 0.9))
    for x in (a.x0 + arm + 0.22, a.x1 - arm - 0.22):
        a.blob((x, a.y1 - back - 0.07, seat + 0.2), (0.18, 0.07, 0.18), "accent")


def _bed(a: _Assembly) -> None:
    head, frame_top, mattress_top = 0.06, 0.3, 0.52
    for x, y in a.corners(0.06):
        a.box((x, y, 0), (x + 0.06, y + 0.06, 0.08), "frame")
    a.box((a.x0, a.y0, 0.08), (a.x1, a.y1 - head, frame_top), "frame")
    a.box((a.x0 + 0.03, a.y0 + 0.03, frame_top), (a.x1 - 0.03, a.y1 - head, mattress_top), "sheet")
    fold = a.y0 + (a.sy - head) * a.rng.uniform(0.55, 0.7)
    a.box((a.x0 + 0.01, a.y0 + 0.01, frame_top + 0.03), (a.x1 - 0.01, fold, mattress_top + 0.03), "blanket")
    a.box((a.x0, a.y1 - head, 0), (a.x1, a.y1, a.h), "frame")
    pillows = 2 if a.sx > 1.2 else 1
    width = (a.sx - 0.1) / pillows
    for i in range(pillows):
        centre = (a.x0 + 0.05 + width * (i + 0.5), a.y1 - head - 0.22, mattress_top + 0.06)
        a.blob(centre, (0.45 * width, 0.18, 0.07), "pillow")


def _chest_of_drawers(a: _Assembly) -> None:
    leg, top = 0.08, 0.03
    for x, y in a.corners(0.05, 0.02):
        a.box((x, y, 0), (x + 0.05, y + 0.05, leg), "wood")
    a.box((a.x0 + 0.01, a.y0 + 0.025, leg), (a.x1 - 0.01, a.y1, a.h - top), "wood")
    a.box((a.x0, a.y0, a.h - top), (a.x1, a.y1, a.h), "wood")
    levels = np.linspace(leg + 0.02, a.h - top - 0.02, int(a.rng.integers(3, 6)) + 1)
    front = a.shade("wood", 1.1)
    for bottom, upper in zip(levels[:-1], levels[1:], strict=True):
        a.box((a.x0 + 0.03, a.y0 + 0.012, bottom + 0.01), (a.x1 - 0.03, a.y0 + 0.025, upper - 0.01), front)
        middle = (bottom + upper) / 2
        for x in (a.x0 + 0.25 * a.sx, a.x1 - 0.25 * a.sx):
            a.box((x - 0.03, a.y0, middle - 0.012), (x + 0.03, a.y0 + 0.012, middle + 0.012), "knob")


def _plant(a: _Assembly) -> None:
    radius = min(a.sx, a.sy) * a.rng.uniform(0.25, 0.32)
    pot = min(0.4, 0.28 * a.h)
    a.disc((0, 0), 0, pot, (0.85 * radius, 0.85 * radius), "pot")
    a.disc((0, 0), 0.85 * pot, pot, (radius, radius), a.shade("pot", 0.9))
    crown = a.h - pot
    a.rod((0, 0, pot), (0, 0, pot + 0.5 * crown), 0.025, "stem", sections=8)
    a.blob((0, 0, pot + 0.65 * crown), (a.sx / 2, a.sy / 2, 0.35 * crown), "leaves")
    for _ in range(int(a.rng.integers(1, 3))):
        dx, dy = a.rng.uniform(-0.15, 0.15, size=2) * (a.sx, a.sy)
        share = a.rng.uniform(0.25, 0.35)
        tuft = a.shade("leaves", a.rng.uniform(0.8, 1.2))
        a.blob((dx, dy, pot + crown * (1 - share)), (a.sx * share, a.sy * share, crown * share), tuft)


def _sink(a: _Assembly) -> None:
    basin_bottom, basin_top = 0.7 * a.h, 0.86 * a.h
    column_y = a.y1 - 0.45 * a.sy
    a.disc((0, column_y), 0, 0.04, (0.13, 0.11), "porcelain")
    a.disc((0, column_y), 0.04, basin_bottom, (0.08, 0.07), "porcelain")
    a.box((a.x0, a.y0, basin_bottom), (a.x1, a.y1, basin_top), "porcelain")
    a.box((a.x0 + 0.06, a.y0 + 0.06, basin_top), (a.x1 - 0.06, a.y1 - 0.14, basin_top + 0.004), "bowl")
    tap_y = a.y1 - 0.07
    a.rod((0, tap_y, basin_top), (0, tap_y, a.h), 0.015, "metal", sections=8)
    a.rod((0, tap_y, a.h - 0.015), (0, tap_y - 0.12, a.h - 0.015), 0.012, "metal", sections=8)


def _toilet(a: _Assembly) -> None:
    tank = 0.18
    bowl = a.sy - tank + 0.04
    centre_y, seat = a.y0 + bowl / 2, 0.5 * a.h
    a.disc((0, centre_y + 0.05), 0, seat - 0.15, (0.11, 0.3 * bowl), "porcelain")
    a.disc((0, centre_y), seat - 0.17, seat - 0.02, (a.sx / 2 - 0.01, bowl / 2 - 0.01), "porcelain")
    a.disc((0, centre_y), seat - 0.02, seat, (a.sx / 2, bowl / 2), "seat")
    a.disc((0, centre_y - 0.02), seat, seat + 0.004, (0.3 * a.sx, 0.3 * bowl), "water")
    a.box((a.x0 + 0.02, a.y1 - tank - 0.05, seat), (a.x1 - 0.02, a.y1 - tank - 0.02, a.h - 0.08), "seat")
    a.box((a.x0 + 0.01, a.y1 - tank, seat - 0.08), (a.x1 - 0.01, a.y1, a.h - 0.03), "porcelain")
    a.box((a.x0, a.y1 - tank - 0.01, a.h - 0.03), (a.x1, a.y1, a.h), "porcelain")


def _stool(a: _Assembly) -> None:
    radius, seat = min(a.sx, a.sy) / 2, a.h - 0.05
    a.disc((0, 0), seat, a.h, (radius, radius), "seat")
    angles = np.pi / 4 + np.arange(4) * np.pi / 2
    feet = 0.75 * radius * np.column_stack([np.cos(angles), np.sin(angles), np.zeros(4)])
    tops = 0.6 * feet + (0, 0, seat)
    for foot, top in zip(feet, tops, strict=True):
        a.rod(tuple(foot), tuple(top), 0.018, "legs", sections=8)
    ring = feet + (tops - feet) * 0.3
    for i in range(4):
        a.rod(tuple(ring[i]), tuple(ring[(i + 1) % 4]), 0.01, "legs", sections=8)


def _towel(a: _Assembly) -> None:
    rail_y, rail_z = a.y0 + 0.03, a.h - 0.015
    a.rod((a.x0, rail_y, rail_z), (a.x1, rail_y, rail_z), 0.012, "metal", sections=8)
    for x in (a.x0 + 0.015, a.x1 - 0.015):
        a.rod((x, rail_y, rail_z), (x, a.y1, rail_z), 0.01, "metal", sections=8)
    left, right = a.x0 + 0.05, a.x1 - 0.05
    a.box((left, a.y0 + 0.004, 0), (right, rail_y - 0.012, rail_z + 0.012), "cloth")
    a.box((left, rail_y + 0.012, 0.3 * a.h), (right, rail_y + 0.03, rail_z + 0.012), a.shade("cloth", 0.85))
    for z in (0.08 * a.h, 0.16 * a.h):
        a.box((left, a.y0, z), (right, a.y0 + 0.004, z + 0.04), "stripe")


def _tv_monitor(a: _Assembly) -> None:
    screen_w = a.sx - 0.1
    screen_z = a.h - screen_w * 9 / 16
    console = min(0.5, screen_z - 0.08)
    a.box((a.x0 + 0.04, a.y0 + 0.04, 0), (a.x1 - 0.04, a.y1 - 0.04, 0.05), a.shade("console", 0.6))
    a.box((a.x0, a.y0 + 0.015, 0.05), (a.x1, a.y1, console), "console")
    for left, right in ((a.x0 + 0.02, -0.005), (0.005, a.x1 - 0.02)):
        a.box((left, a.y0, 0.07), (right, a.y0 + 0.015, console - 0.02), a.shade("console", 1.1))
    a.box((-0.15, -0.1, console), (0.15, 0.1, console + 0.015), "bezel")
    a.box((-0.04, 0.0, console), (0.04, 0.04, screen_z + 0.1), "bezel")
    a.box((-screen_w / 2, -0.02, screen_z), (screen_w / 2, 0.02, a.h), "bezel")
    a.box((0.02 - screen_w / 2, -0.025, screen_z + 0.02), (screen_w / 2 - 0.02, -0.02, a.h - 0.02), "screen")


def _shower(a: _Assembly) -> None:
    tray, glass_top, pane = 0.08, 0.92 * a.h, 0.01
    a.box((a.x0, a.y0, 0), (a.x1, a.y1, tray), "tray")
    a.disc((0, 0), tray, tray + 0.004, (0.04, 0.04), "metal")
    entrance = a.x0 + a.sx * a.rng.uniform(0.5, 0.6)
    a.box((a.x0, a.y0, tray), (entrance, a.y0 + pane, glass_top), "glass")
    for x in (a.x0, a.x1 - pane):
        a.box((x, a.y0 + pane, tray), (x + pane, a.y1, glass_top), "glass")
    a.box((a.x0, a.y0, glass_top), (a.x1, a.y0 + 0.02, glass_top + 0.02), "metal")
    pipe_y = a.y1 - 0.04
    a.rod((0, pipe_y, tray), (0, pipe_y, a.h - 0.015), 0.015, "metal", sections=8)
    a.rod((0, pipe_y, a.h - 0.015), (0, pipe_y - 0.25, a.h - 0.015), 0.012, "metal", sections=8)
    a.disc((0, pipe_y - 0.25), a.h - 0.05, a.h - 0.02, (0.1, 0.1), "metal")
    a.box((-0.06, pipe_y - 0.04, 1.0), (0.06, a.y1 - 0.01, 1.12), "metal")


def _bathtub(a: _Assembly) -> None:
    wall, floor = 0.07, 0.12
    a.box((a.x0, a.y0, 0), (a.x1, a.y0 + wall, a.h - 0.03), "panel")
    a.box((a.x0, a.y0, a.h - 0.03), (a.x1, a.y0 + wall + 0.01, a.h), "enamel")
    a.box((a.x0, a.y1 - wall, 0), (a.x1, a.y1, a.h), "enamel")
    for x in (a.x0, a.x1 - wall):
        a.box((x, a.y0 + wall, 0), (x + wall, a.y1 - wall, a.h), "enamel")
    a.box((a.x0 + wall, a.y0 + wall, 0), (a.x1 - wall, a.y1 - wall, floor), "inside")
    tap_x = a.x1 - wall - 0.12
    a.rod((tap_x, a.y1 - wall / 2, a.h - 0.05), (tap_x, a.y1 - wall - 0.12, a.h - 0.05), 0.015, "metal", 8)


def _counter(a: _Assembly) -> None:
    plinth, top = 0.1, 0.04
    a.box((a.x0, a.y0 + 0.06, 0), (a.x1, a.y1, plinth), a.shade("body", 0.5))
    a.box((a.x0, a.y0 + 0.03, plinth), (a.x1, a.y1, a.h - top), "body")
    a.box((a.x0, a.y0, a.h - top), (a.x1, a.y1, a.h - 0.006), "top")
    edges = np.linspace(a.x0, a.x1, max(2, round(a.sx / 0.5)) + 1)
    drawer = a.h - top - 0.16
    front = a.shade("body", 1.1)
    for left, right in zip(edges[:-1], edges[1:], strict=True):
        a.box((left + 0.005, a.y0 + 0.015, plinth + 0.01), (right - 0.005, a.y0 + 0.03, drawer - 0.01), front)
        a.box((left + 0.005, a.y0 + 0.015, drawer), (right - 0.005, a.y0 + 0.03, a.h - top - 0.01), front)
        middle = (left + right) / 2
        a.box((middle - 0.06, a.y0 + 0.005, drawer + 0.06), (middle + 0.06, a.y0 + 0.015, drawer + 0.08), "metal")
    hob_x = a.rng.uniform(a.x0 + 0.35, a.x1 - 0.35)
    a.box((hob_x - 0.3, a.y0 + 0.08, a.h - 0.008), (hob_x + 0.3, a.y0 + 0.58, a.h - 0.002), "hob")
    for dx, dy in ((-0.14, 0.13), (0.14, 0.13), (-0.14, 0.37), (0.14, 0.37)):
        a.disc((hob_x + dx, a.y0 + 0.08 + dy), a.h - 0.003, a.h, (0.08, 0.08), "burner")


def _fireplace(a: _Assembly) -> None:
    hearth, mantel, front = 0.05, a.h - 0.08, a.y0 + 0.06
    pillar = a.sx * a.rng.uniform(0.15, 0.22)
    left, right = a.x0 + 0.05 + pillar, a.x1 - 0.05 - pillar  # the opening
    lintel = mantel * a.rng.uniform(0.6, 0.7)
    a.box((a.x0, a.y0, 0), (a.x1, a.y1, hearth), "hearth")
    a.box((a.x0 + 0.05, front, hearth), (left, a.y1, mantel), "surround")
    a.box((right, front, hearth), (a.x1 - 0.05, a.y1, mantel), "surround")
    a.box((left, front, lintel), (right, a.y1, mantel), "surround")
    a.box((left, a.y0 + 0.2, hearth), (right, a.y1, lintel), "firebox")
    a.box((a.x0, a.y0, mantel), (a.x1, a.y1, a.h), "mantel")
    log_y, log = a.y0 + 0.13, 0.04
    span = 0.3 * (right - left)
    for dx in (-0.25 * span, 0.25 * span):
        a.rod((dx - span / 2, log_y, hearth + log), (dx + span / 2, log_y, hearth + log), log, "log", 8)
    a.cone((0, log_y), hearth + log, a.rng.uniform(0.18, 0.28), 0.12, "flame")


def _gym_equipment(a: _Assembly) -> None:
    """A treadmill; the user faces +y, so the console stands at the wall end."""
    deck = 0.2
    a.box((a.x0 + 0.06, a.y0, 0), (a.x1 - 0.06, a.y1 - 0.1, deck - 0.02), "frame")
    a.box((a.x0 + 0.12, a.y0 + 0.02, deck - 0.02), (a.x1 - 0.12, a.y1 - 0.45, deck), "belt")
    a.box((a.x0 + 0.06, a.y1 - 0.45, 0), (a.x1 - 0.06, a.y1 - 0.1, 0.35), "accent")
    for x in (a.x0 + 0.02, a.x1 - 0.08):
        a.box((x, a.y1 - 0.14, 0), (x + 0.06, a.y1 - 0.04, a.h - 0.12), "frame")
        a.rod((x + 0.03, a.y1 - 0.1, 1.0), (x + 0.03, a.y1 - 0.75, 1.0), 0.02, "grip", sections=8)
    a.box((a.x0, a.y1 - 0.3, a.h - 0.15), (a.x1, a.y1, a.h), "frame")
    a.box((a.x0 + 0.1, a.y1 - 0.305, a.h - 0.13), (a.x1 - 0.1, a.y1 - 0.3, a.h - 0.03), "accent")


def _seating(a: _Assembly) -> None:
    """A wing-back armchair: one seat, rolled arms, a tall back with wings."""
    leg, arm, back = 0.1, 0.17 * a.sx, 0.22 * a.sy
    seat, arm_top = 0.45 * a.h, 0.6 * a.h
    for x, y in a.corners(0.05, 0.04):
        a.box((x, y, 0), (x + 0.05, y + 0.05, leg), "legs")
    a.box((a.x0 + arm, a.y0, leg), (a.x1 - arm, a.y1 - back, seat - 0.1), a.shade("fabric", 0.85))
    a.box((a.x0 + arm, a.y0, seat - 0.1), (a.x1 - arm, a.y1 - back, seat), "fabric")
    a.box((a.x0, a.y1 - back, leg), (a.x1, a.y1, a.h), a.shade("fabric", 0.95))
    side = a.shade("fabric", 0.9)
    for x in (a.x0, a.x1 - arm):
        a.box((x, a.y0 + 0.04, leg), (x + arm, a.y1 - back, arm_top - arm / 2), side)
        roll = arm_top - arm / 2
        a.rod((x + arm / 2, a.y0 + 0.04, roll), (x + arm / 2, a.y1 - back, roll), arm / 2, side)
        a.box((x, a.y1 - back - 0.2, arm_top), (x + 0.7 * arm, a.y1 - back, a.h - 0.08), "fabric")


def _clothes(a: _Assembly) -> None:
    """A clothes rail with garments of mixed colours hanging from it."""
    rail = a.h - 0.02
    for x in (a.x0 + 0.02, a.x1 - 0.02):
        a.rod((x, a.y0, 0.02), (x, a.y1, 0.02), 0.02, "rack", sections=8)
        a.rod((x, 0, 0.02), (x, 0, a.h), 0.018, "rack", sections=8)
    a.rod((a.x0 + 0.02, 0, rail), (a.x1 - 0.02, 0, rail), 0.015, "rack", sections=8)
    for x in np.linspace(a.x0 + 0.12, a.x1 - 0.12, int(a.rng.integers(4, 8))):
        length = a.rng.uniform(0.55, 1.0)
        depth = a.rng.uniform(0.35, min(0.45, a.sy - 0.02))
        a.box((x - 0.025, -depth / 2, rail - 0.06 - length), (x + 0.025, depth / 2, rail - 0.06), a.fresh("garment"))
        a.rod((x, 0, rail - 0.06), (x, 0, rail), 0.006, "rack", sections=6)


_BUILDERS: dict[str, Callable[[_Assembly], None]] = {
    "chair": _chair, "table": _table, "picture": _picture, "cabinet": _cabinet, "cushion": _cushion,
    "sofa": _sofa, "bed": _bed, "chest_of_drawers": _chest_of_drawers, "plant": _plant, "sink": _sink,
    "toilet": _toilet, "stool": _stool, "towel": _towel, "tv_monitor": _tv_monitor, "shower": _shower,
    "bathtub": _bathtub, "counter": _counter, "fireplace": _fireplace, "gym_equipment": _gym_equipment,
    "seating": _seating, "clothes": _clothes,
}  # fmt: skip


def _check_category(category: str) -> None:
    if category not in _BUILDERS:
        raise unknown("object category", category, CATEGORIES)


def object_size(category: str, rng: np.random.Generator) -> tuple[float, float, float]:
    """Sample an instance's (size_x, size_y, height) in metres; the front faces -y.

    Footprints stay within 2 x 2 m; wall-mounted categories are at most 0.1 m deep along y.
    """
    _check_category(category)
    (x_lo, x_hi), (y_lo, y_hi), (z_lo, z_hi) = _SIZE_RANGES[category]
    return float(rng.uniform(x_lo, x_hi)), float(rng.uniform(y_lo, y_hi)), float(rng.uniform(z_lo, z_hi))


def mount_height(category: str) -> float:
    """Height of the object's bottom above the floor (0 for everything that stands on the floor)."""
    _check_category(category)
    return _MOUNT_HEIGHTS.get(category, 0.0)


def object_mesh(category: str, size: tuple[float, float, float], rng: np.random.Generator) -> trimesh.Trimesh:
    """Build one instance of a category as a coloured mesh filling the box of ``size``.

    The mesh spans exactly [-sx/2, sx/2] x [-sy/2, sy/2] x [0, height] in the local frame (front
    towards -y) and carries RGBA per-face colours drawn from the category's palette.
    """
    _check_category(category)
    if len(size) != 3 or min(size) <= 0:
        raise SavibenchError(f"object size {tuple(size)!r} for {category!r} is not three positive lengths; "
                             "pass (size_x, size_y, height) in metres, e.g. from object_size().")
    assembly = _Assembly(category, size, rng)
    _BUILDERS[category](assembly)
    return assembly.mesh()


def room_colours(room_type: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(floor_rgba, wall_rgba) uint8 colours for one room, characteristic of its type."""
    if room_type not in _ROOM_BASES:
        raise unknown("room type", room_type, ROOM_TYPES)
    floor, wall = _ROOM_BASES[room_type]
    return _varied(floor, rng, spread=0.04), _varied(wall, rng, spread=0.03)
