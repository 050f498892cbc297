"""The navigation grid: nodes at 1 m cell centres where the agent fits, edges where it can move.

An edge joins two 4-adjacent cells when no wall lies between them (a doorway is an opening) and the
agent's disc, swept from one centre to the other, clears every floor-standing object footprint.
Geodesic distances are shortest paths on this graph (scipy.sparse.csgraph).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, shortest_path

from savibench.sim.types import Doorway

AGENT_RADIUS = 0.2  # m
VIEW_RADIUS = 1.0  # m: view points are nodes within this distance of an object's footprint that see it
_STEPS = ((1, 0), (0, 1), (-1, 0), (0, -1))  # cell offsets of headings 0..3


def door_edges(doorways: tuple[Doorway, ...] | list[Doorway]) -> set[tuple[int, int, int, int]]:
    """The cell pairs (i, j, i2, j2) that each doorway or wide opening opens, in both directions."""
    opened = set()
    for door in doorways:
        for ex, ey in door.edge_centres:
            if door.axis == 1:  # wall along y at x = ex: joins cells (ex-1, j) and (ex, j)
                a, b = (round(ex) - 1, int(np.floor(ey))), (round(ex), int(np.floor(ey)))
            else:
                a, b = (int(np.floor(ex)), round(ey) - 1), (int(np.floor(ex)), round(ey))
            opened.add((*a, *b))
            opened.add((*b, *a))
    return opened


def _blocked_by(rects: np.ndarray, x0: np.ndarray, y0: np.ndarray, x1: np.ndarray, y1: np.ndarray) -> np.ndarray:
    """For axis-aligned segments (x0,y0)-(x1,y1), whether they pass through any inflated rectangle."""
    if len(rects) == 0:
        return np.zeros(len(x0), dtype=bool)
    r = rects[None, :, :] + np.array([-AGENT_RADIUS, -AGENT_RADIUS, AGENT_RADIUS, AGENT_RADIUS])
    sx0, sx1 = np.minimum(x0, x1)[:, None], np.maximum(x0, x1)[:, None]
    sy0, sy1 = np.minimum(y0, y1)[:, None], np.maximum(y0, y1)[:, None]
    hit = (sx1 > r[..., 0]) & (sx0 < r[..., 2]) & (sy1 > r[..., 1]) & (sy0 < r[..., 3])
    return hit.any(axis=1)


def wall_graph(cell_room: np.ndarray, opened: set) -> np.ndarray:
    """(W*H, 4) forward table over all cells (index i*H + j) given walls and doorways only."""
    w, h = cell_room.shape
    ii, jj = np.meshgrid(np.arange(w), np.arange(h), indexing="ij")
    ii, jj = ii.ravel(), jj.ravel()
    forward = -np.ones((w * h, 4), dtype=np.int64)
    for heading, (di, dj) in enumerate(_STEPS):
        ni, nj = ii + di, jj + dj
        inside = (ni >= 0) & (ni < w) & (nj >= 0) & (nj < h)
        ci, cj = np.clip(ni, 0, w - 1), np.clip(nj, 0, h - 1)
        same_room = inside & (cell_room[ii, jj] == cell_room[ci, cj]) & (cell_room[ii, jj] >= 0)
        through_door = np.array([(a, b, c, d) in opened for a, b, c, d in zip(ii, jj, ni, nj, strict=True)], dtype=bool)
        forward[:, heading] = np.where(same_room | through_door, ci * h + cj, -1)
    return forward


def cell_graph(cell_room: np.ndarray, walls: np.ndarray, obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Free cells (M, 2) and their forward table (M, 4): the cell index reached by heading h, or -1.

    ``walls`` is :func:`wall_graph`'s table; ``obstacles`` are (K, 4) footprint rectangles.
    """
    w, h = cell_room.shape
    ii, jj = np.divmod(np.arange(w * h), h)
    cx, cy = ii + 0.5, jj + 0.5
    free = (cell_room.ravel() >= 0) & ~_blocked_by(obstacles, cx, cy, cx, cy)
    index = -np.ones(w * h, dtype=np.int64)
    cells = np.nonzero(free)[0]
    index[cells] = np.arange(len(cells))
    forward = -np.ones((len(cells), 4), dtype=np.int64)
    for heading, (di, dj) in enumerate(_STEPS):
        target = walls[cells, heading]
        ok = target >= 0
        target_index = np.where(ok, index[np.maximum(target, 0)], -1)
        x0, y0 = cx[cells], cy[cells]
        blocked = _blocked_by(obstacles, x0, y0, x0 + di, y0 + dj)
        forward[:, heading] = np.where(ok & ~blocked, target_index, -1)
    return np.stack([ii[cells], jj[cells]], axis=1), forward


def adjacency(forward: np.ndarray) -> coo_matrix:
    """Sparse adjacency (unit weights) of a forward table."""
    src, heading = np.nonzero(forward >= 0)
    n = len(forward)
    return coo_matrix((np.ones(len(src)), (src, forward[src, heading])), shape=(n, n))


def components(forward: np.ndarray) -> np.ndarray:
    """Connected-component label of every cell of a forward table."""
    return connected_components(adjacency(forward), directed=False)[1]


def all_pairs_geodesic(forward: np.ndarray) -> np.ndarray:
    """(N, N) float32 geodesic distances in metres (edges are 1 m)."""
    return shortest_path(adjacency(forward).tocsr(), method="D", unweighted=True).astype(np.float32)


def footprint_distance(points: np.ndarray, footprints: np.ndarray) -> np.ndarray:
    """(K, M) distance from each of M points (x, y, ...) to each of K rectangles (x0, y0, x1, y1)."""
    fp = np.asarray(footprints, float).reshape(-1, 4)[:, None, :]
    x, y = points[None, :, 0], points[None, :, 1]
    dx = np.maximum(np.maximum(fp[..., 0] - x, x - fp[..., 2]), 0.0)
    dy = np.maximum(np.maximum(fp[..., 1] - y, y - fp[..., 3]), 0.0)
    return np.hypot(dx, dy)


def view_points(node_positions: np.ndarray, footprint: tuple[float, float, float, float],
                radius: float = VIEW_RADIUS) -> np.ndarray:
    """Indices of nodes within ``radius`` of a footprint rectangle (x0, y0, x1, y1): the candidates for
    view points, before :func:`savibench.sim.visibility.visible_nodes` keeps those that see the object."""
    return np.nonzero(footprint_distance(node_positions, footprint)[0] <= radius + 1e-9)[0]
