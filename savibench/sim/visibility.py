"""Which navigation nodes see an object: the rule that makes a node one of its view points.

A node within :data:`~savibench.sim.navgrid.VIEW_RADIUS` of an object's footprint is a view point when
the camera there (at :data:`~savibench.sim.types.EAR_HEIGHT`) sees at least one of the object's sample
points: a 3 x 3 grid over its footprint at half and near full height. A point is seen when it falls in
the image of one of the four headings (90 degree field of view both ways, so the vertical offset may
not exceed the horizontal one) and the straight segment from the eye to it crosses no wall, lintel or
other object. Occluders are boxes: the walls exactly as meshed, every other object as its bounding box
(which holds its mesh), so a segment found clear here is clear in the rendered mesh too.
"""

from __future__ import annotations

import numpy as np

from savibench.sim import navgrid
from savibench.sim.types import EAR_HEIGHT

_FRACTIONS = np.array([0.2, 0.5, 0.8])  # where the sample points sit across the footprint
_HEIGHTS = np.array([0.5, 0.95])  # and at which fractions of the object's height
_EPS = 1e-9


def object_box(footprint: tuple[float, float, float, float], base: float, height: float) -> np.ndarray:
    """(6,) axis-aligned box (x0, y0, z0, x1, y1, z1) of an object from its footprint, base and height."""
    x0, y0, x1, y1 = footprint
    return np.array([x0, y0, base, x1, y1, base + height], dtype=float)


def sample_points(box: np.ndarray) -> np.ndarray:
    """(18, 3) points of an object's box that a camera must see one of: a footprint grid at two heights."""
    lo, hi = box[:3], box[3:]
    fx, fy, fz = np.meshgrid(_FRACTIONS, _FRACTIONS, _HEIGHTS, indexing="ij")
    fractions = np.stack([fx.ravel(), fy.ravel(), fz.ravel()], axis=1)
    return lo + fractions * (hi - lo)


def segments_blocked(starts: np.ndarray, ends: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """(R,) whether each segment starts[r] -> ends[r] passes through any of the (K, 6) boxes (slab test)."""
    if len(boxes) == 0 or len(starts) == 0:
        return np.zeros(len(starts), dtype=bool)
    direction = (ends - starts)[:, None, :]
    safe = np.where(np.abs(direction) < _EPS, _EPS, direction)
    t_lo = (boxes[None, :, :3] - starts[:, None, :]) / safe
    t_hi = (boxes[None, :, 3:] - starts[:, None, :]) / safe
    enter = np.minimum(t_lo, t_hi).max(axis=2)
    leave = np.maximum(t_lo, t_hi).min(axis=2)
    # an axis the segment does not move along: inside the slab or never
    flat = np.abs(direction) < _EPS
    outside = flat & ((starts[:, None, :] < boxes[None, :, :3]) | (starts[:, None, :] > boxes[None, :, 3:]))
    hit = (enter < leave) & (leave > 0.0) & (enter < 1.0) & ~outside.any(axis=2)
    return hit.any(axis=1)


def in_some_view(eyes: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(R,) whether points[r] lies in the 90 x 90 degree image of one of the four headings at eyes[r]."""
    offset = points - eyes
    return np.abs(offset[:, 2]) <= np.abs(offset[:, :2]).max(axis=1)


def visible_nodes(node_positions: np.ndarray, box: np.ndarray, occluders: np.ndarray,
                  radius: float = navgrid.VIEW_RADIUS) -> np.ndarray:
    """Indices of the nodes within ``radius`` of the box's footprint from which it is seen (see module doc).

    ``occluders`` (K, 6) are the walls' and the other objects' boxes; the object's own box is not among them.
    """
    footprint = (box[0], box[1], box[3], box[4])
    near = navgrid.view_points(node_positions, footprint, radius)
    if len(near) == 0:
        return near
    points = sample_points(box)
    eyes = node_positions[near] + np.array([0.0, 0.0, EAR_HEIGHT])
    starts = np.repeat(eyes, len(points), axis=0)
    ends = np.tile(points, (len(near), 1))
    relevant = occluders[_boxes_near(occluders, box, radius)]
    seen = in_some_view(starts, ends) & ~segments_blocked(starts, ends, relevant)
    return near[seen.reshape(len(near), len(points)).any(axis=1)]


def _boxes_near(boxes: np.ndarray, box: np.ndarray, radius: float) -> np.ndarray:
    """Mask of the boxes whose footprint comes within ``radius`` + 1 m of ``box``'s (the rest cannot occlude)."""
    if len(boxes) == 0:
        return np.zeros(0, dtype=bool)
    margin = radius + 1.0
    return ((boxes[:, 0] <= box[3] + margin) & (boxes[:, 3] >= box[0] - margin)
            & (boxes[:, 1] <= box[4] + margin) & (boxes[:, 4] >= box[1] - margin))
