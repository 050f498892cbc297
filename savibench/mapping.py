"""The agent's own map and planner: an occupancy grid built from depth, and shortest paths over the lattice
of poses the agent can take. Shared by the planner agents (Gan et al., the planner diagnostics) and AV-WaN.

Everything here is in the episode-start frame of the ``pose`` observation (forward, rightward, in metres;
heading in radians, positive to the left; see :mod:`savibench.goal_estimate`) and uses only what the agent
senses: its depth view and its pose. It never reads the scene's navigation graph.

*The map* (:class:`OccupancyMap`): a square grid of ``cell_size`` cells (0.1 m, AV-WaN's resolution) centred
on the start pose. Each depth pixel is back-projected through the camera (``EAR_HEIGHT`` above the floor,
``HFOV_DEGREES`` horizontal field of view, square pixels, z-depth normalised over ``MAX_DEPTH``, as
:mod:`savibench.sim.render` draws it); pixels at the far limit saw nothing and are skipped. A point lower
than 2.0 m explores its cell; one between 0.5 and 2.0 m high also makes it an obstacle (AV-WaN's thresholds:
the floor and low things are free, a door's lintel at 2.1 m is not in the way). Cells only ever gain
information: the homes do not change during an episode.

*The planner* (:class:`LatticePlanner`): FORWARD moves 1 m and turns are quarter turns, so the agent always
stands on a 1 m lattice of (node, heading) states rooted at its start pose. A move between two nodes is
blocked where the map has an obstacle cell lying wholly within ``clearance`` (the agent's radius, 0.2 m) of
the segment between them, so that a wall's face 0.45 m from a node does not block the moves along it, or
where the agent already bumped into something making that move; unexplored cells count as free. Shortest paths
are scipy's Dijkstra over the states, a move costing 1 (metres, as SPL counts them) and a turn
``TURN_COST``, so that of the shortest paths the one with the fewest turns is taken. The graph is cut to
the box around everything mapped, visited and aimed at, plus a margin: beyond it everything is unexplored
and free, so no shortest path needs to leave it.

*The acoustic map* (:class:`AcousticMap`): AV-WaN's 1 m grid of the intensity heard at each node stood on,
the intensity read from the spectrogram observation by :func:`received_intensity`.

:class:`Navigator` puts the map and the planner together for one episode: map the view, notice a collision (a
FORWARD that left the pose unchanged), replan, and return the first action towards a goal point.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from savibench.errors import SavibenchError
from savibench.goal_estimate import heading_rotation
from savibench.planning import MOVE_FORWARD, STOP, TURN_LEFT, TURN_RIGHT
from savibench.sim.audio import N_FFT, POOL, WIN_LENGTH
from savibench.sim.navgrid import AGENT_RADIUS
from savibench.sim.render import HFOV_DEGREES, MAX_DEPTH
from savibench.sim.types import EAR_HEIGHT

CELL_SIZE = 0.1  # m
MAP_HALF_EXTENT = 50.0  # m from the start pose to the map's edge: room for the largest preset's homes
OBSTACLE_HEIGHTS = (0.5, 2.0)  # m: a point this high is an obstacle; one below the top explores its cell
UNEXPLORED, FREE, OBSTACLE = 0, 1, 2  # cell states of OccupancyMap.states and the egocentric crops
TURN_COST = 0.01  # a turn's cost against a 1 m move: it only breaks ties between paths of equal length
LATTICE_STEPS = np.array([[1, 0], [0, -1], [-1, 0], [0, 1]])  # node offset of FORWARD, per quarter turn left
BOX_MARGIN = 2  # nodes of free lattice kept around the planning box
ONSET_LEVEL = 0.01  # a time block whose energy reaches this share of the loudest block's is the onset
HANN_POWER = 0.375  # mean of the squared Hann window: the share of a frame's power it keeps


def depth_points(depth: np.ndarray) -> np.ndarray:
    """A depth view (H, W) or (H, W, 1), normalised to [0, 1] -> (K, 3) [forward, rightward, height] in metres
    of the surface points it saw, relative to the floor under the camera; far-limit pixels are left out."""
    depth = np.asarray(depth, dtype=np.float64)
    depth = depth[..., 0] if depth.ndim == 3 else depth
    if depth.ndim != 2 or depth.shape[0] != depth.shape[1]:
        raise SavibenchError(f"a depth view must be square (H, W) or (H, W, 1), got shape {depth.shape}.")
    size = depth.shape[0]
    coords = (2 * (np.arange(size) + 0.5) / size - 1) * np.tan(np.radians(HFOV_DEGREES) / 2)
    right, up = np.meshgrid(coords, -coords)  # as the renderer's camera rays: +up at the top row
    forward = depth * MAX_DEPTH
    seen = (depth > 0) & (depth < 1)
    return np.stack([forward[seen], (forward * right)[seen], EAR_HEIGHT + (forward * up)[seen]], axis=1)


def lattice_pose(pose: np.ndarray) -> tuple[int, int, int]:
    """A ``pose`` observation -> its lattice state (forward node, rightward node, quarter turns left mod 4)."""
    return int(np.rint(pose[0])), int(np.rint(pose[1])), int(np.rint(pose[2] / (np.pi / 2))) % 4


class OccupancyMap:
    """The allocentric occupancy grid of one episode, in the start frame; cell (a, b) is centred at
    forward ``(a - centre) * cell_size`` and rightward ``(b - centre) * cell_size``."""

    def __init__(self, half_extent: float = MAP_HALF_EXTENT, cell_size: float = CELL_SIZE):
        cells_per_metre = 1.0 / cell_size
        if cell_size <= 0 or abs(cells_per_metre - round(cells_per_metre)) > 1e-9:
            raise SavibenchError(f"the map's cell size must divide 1 m, got {cell_size} m (try 0.1, 0.2 or 0.25).")
        self.cell_size = cell_size
        self.cells_per_metre = round(cells_per_metre)
        self.centre = round(half_extent / cell_size)
        self.size = 2 * self.centre + 1
        self.explored = np.zeros((self.size, self.size), dtype=bool)
        self.obstacle = np.zeros((self.size, self.size), dtype=bool)
        self.bounds: tuple[int, int, int, int] | None = None  # explored cells' (a min, a max, b min, b max)

    def cells(self, points: np.ndarray) -> np.ndarray:
        """(K, 2) start-frame points in metres -> (K, 2) int cell indices (possibly outside the grid)."""
        return np.rint(np.asarray(points) / self.cell_size).astype(np.int64) + self.centre

    def add_view(self, depth: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Project one depth view, seen from ``pose`` (4,), into the map; the (K, 2) cells it made obstacles."""
        points = depth_points(depth)
        low, high = OBSTACLE_HEIGHTS
        points = points[points[:, 2] < high]
        pose = np.asarray(pose, dtype=np.float64)
        where = pose[:2] + points[:, :2] @ heading_rotation(pose[2:3])[0].T
        cells = self.cells(where)
        inside = ((cells >= 0) & (cells < self.size)).all(axis=1)
        cells, blocking = cells[inside], points[inside, 2] > low
        if len(cells) == 0:
            return np.zeros((0, 2), dtype=np.int64)
        self.explored[cells[:, 0], cells[:, 1]] = True
        blocked = cells[blocking]
        fresh = blocked[~self.obstacle[blocked[:, 0], blocked[:, 1]]]
        self.obstacle[blocked[:, 0], blocked[:, 1]] = True
        low_corner = np.array([cells[:, 0].min(), cells[:, 1].min()])  # per column: faster than axis=0
        high_corner = np.array([cells[:, 0].max(), cells[:, 1].max()])
        if self.bounds is not None:
            low_corner = np.minimum(low_corner, self.bounds[::2])
            high_corner = np.maximum(high_corner, self.bounds[1::2])
        self.bounds = (int(low_corner[0]), int(high_corner[0]), int(low_corner[1]), int(high_corner[1]))
        return fresh

    def states(self) -> np.ndarray:
        """(size, size) int8: UNEXPLORED, FREE or OBSTACLE per cell."""
        return np.where(self.obstacle, OBSTACLE, np.where(self.explored, FREE, UNEXPLORED)).astype(np.int8)

    def egocentric_crop(self, pose: np.ndarray, size: int) -> np.ndarray:
        """(size, size) int8 cell states around the agent at ``pose``, turned to its heading (see
        :func:`egocentric_cells`; AV-WaN's policy input). Cells beyond the map are UNEXPLORED."""
        cells, inside = egocentric_cells(pose, size, self.cell_size, self.centre, self.size)
        crop = np.full(size * size, UNEXPLORED, dtype=np.int8)
        flat = (cells[:, 0] * self.size + cells[:, 1])[inside]  # flat indices: one gather per layer
        obstacle, explored = self.obstacle.ravel()[flat], self.explored.ravel()[flat]
        crop[inside] = np.where(obstacle, OBSTACLE, np.where(explored, FREE, UNEXPLORED))
        return crop.reshape(size, size)


def egocentric_cells(pose: np.ndarray, size: int, cell_size: float, centre: int, grid_size: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The cells of a (size, size) crop of a start-frame grid around the agent at ``pose``, turned to its
    heading: the agent in crop cell (size // 2, size // 2) facing row 0, its right towards the last column.
    Returns (size*size, 2) grid indices, row-major, and whether each lies on the grid.

    A pose on the grid's cell centres (every lattice pose: cells divide 1 m) takes the crop's integer offsets
    turned by its whole quarter turns; any other pose rounds each turned offset from its own position. The two
    agree wherever both apply: the turned offsets are whole cells, so rounding never meets a tie."""
    if size < 1:
        raise SavibenchError(f"a crop needs a size of at least 1 cell, got {size}.")
    pose = np.asarray(pose, dtype=np.float64)
    quarter_turns = int(np.rint(pose[2] / (np.pi / 2)))  # exact quarter turns: no resampling
    scaled = pose[:2] / cell_size
    if np.all(np.abs(scaled - np.rint(scaled)) < 1e-6):
        here = np.rint(scaled).astype(np.int64) + centre
        cells = here + _turned_offsets(size, quarter_turns % 4)
        if here.min() - size // 2 >= 0 and here.max() + size // 2 < grid_size:  # the whole crop is on the grid
            return cells, np.ones(len(cells), dtype=bool)
    else:
        offsets = _turned_offsets(size, 0) * cell_size
        where = pose[:2] + offsets @ heading_rotation(np.array([quarter_turns * (np.pi / 2)]))[0].T
        cells = np.rint(where / cell_size).astype(np.int64) + centre
    return cells, ((cells >= 0) & (cells < grid_size)).all(axis=1)


@functools.lru_cache(maxsize=32)
def _turned_offsets(size: int, quarter_turns: int) -> np.ndarray:
    """(size*size, 2) int64 (forward, rightward) cell offsets of a crop's cells from the agent's, row-major,
    turned by ``quarter_turns`` (0..3) to the left: R(h) of :func:`heading_rotation` with its exact entries."""
    ahead, right = np.meshgrid(size // 2 - np.arange(size), np.arange(size) - size // 2, indexing="ij")
    cos, sin = ((1, 0), (0, 1), (-1, 0), (0, -1))[quarter_turns]
    ahead, right = ahead.ravel(), right.ravel()
    offsets = np.stack([cos * ahead + sin * right, cos * right - sin * ahead], axis=1).astype(np.int64)
    offsets.flags.writeable = False
    return offsets


def received_intensity(spectrogram: np.ndarray) -> float:
    """The intensity AV-WaN's acoustic map records, read from one (65, 26, 2) spectrogram observation; 0 when
    it is all zeros (silent).

    AV-WaN takes the mean square of the 150 waveform samples after the onset (the first sample above 10 % of
    the peak). The env gives only the spectrogram (log1p of 4x4 block means of STFT magnitudes), so this is its
    spectral counterpart: each block mean, expm1-ed, stands for the magnitudes of its 4 bins x 4 frames;
    Parseval turns a time block's squared magnitudes into the mean square of the samples those frames saw
    (over the Hann window's power), times 4/pi because the square of a block's mean magnitude underestimates
    the mean of its squares by that factor for noise-like sound; the onset is the first time block (40 ms) whose
    energy reaches 1 % of the loudest block's (10 % in amplitude, AV-WaN's threshold), and the intensity is the
    mean square, averaged over the ears, of that block or the next, whichever is louder (an onset inside a block
    leaves part of it silent, as does the padding before the first frame). White noise of mean square s reads
    0.95-1.1 s."""
    magnitude = np.expm1(np.asarray(spectrogram, dtype=np.float64))
    if magnitude.shape != (65, 26, 2):
        raise SavibenchError(f"a spectrogram observation is (65, 26, 2), got shape {magnitude.shape}.")
    if not magnitude.any():
        return 0.0
    block_energy = POOL * (magnitude**2).sum(axis=0)  # (26 time blocks, 2 ears): one frame's |X|^2, one-sided
    mean_square = 2 * block_energy / (N_FFT * WIN_LENGTH * HANN_POWER) * (4 / np.pi)
    loudness = mean_square.mean(axis=1)
    onset = int(np.argmax(loudness >= ONSET_LEVEL * loudness.max()))
    return float(loudness[onset : onset + 2].max())


class AcousticMap:
    """AV-WaN's acoustic map of one episode: the intensity heard at each lattice node the agent stood on
    (1 m cells in the start frame). A cell still at 0 takes the intensity as it is, a written one the mean of
    old and new (SS's ``average_intensity``); a silent step brings 0, so it halves what it lands on."""

    def __init__(self, half_extent: float = MAP_HALF_EXTENT):
        self.centre = round(half_extent)
        self.size = 2 * self.centre + 1
        self.intensity = np.zeros((self.size, self.size), dtype=np.float32)

    def add(self, pose: np.ndarray, intensity: float) -> None:
        """Write the intensity heard at ``pose`` into its node's cell."""
        f, r, _ = lattice_pose(pose)
        a, b = f + self.centre, r + self.centre
        if not (0 <= a < self.size and 0 <= b < self.size):
            raise SavibenchError(f"pose ({f}, {r}) is beyond the acoustic map's {self.centre} m; make it larger.")
        old = self.intensity[a, b]
        self.intensity[a, b] = intensity if old == 0 else 0.5 * intensity + 0.5 * old

    def egocentric_crop(self, pose: np.ndarray, size: int) -> np.ndarray:
        """(size, size) float32 intensities around the agent at ``pose``, turned to its heading as
        :func:`egocentric_cells` lays them out (AV-WaN's crop is 20); 0 beyond the map."""
        cells, inside = egocentric_cells(pose, size, 1.0, self.centre, self.size)
        crop = np.zeros(size * size, dtype=np.float32)
        crop[inside] = self.intensity[cells[inside, 0], cells[inside, 1]]
        return crop.reshape(size, size)


@dataclass
class Plan:
    """One planning result: the first action, the snapped goal node and the path of lattice states."""

    action: int  # MOVE_FORWARD, TURN_LEFT or TURN_RIGHT; STOP when the agent stands on the goal node
    goal_node: tuple[int, int]  # the reachable node nearest the goal point
    path: list[tuple[int, int, int]] = field(default_factory=list)  # (node f, node r, quarter turns), from here
    length: float = 0.0  # metres of the path


class LatticePlanner:
    """Shortest paths over the 1 m pose lattice of one episode, on an :class:`OccupancyMap`."""

    def __init__(self, occupancy: OccupancyMap, clearance: float = AGENT_RADIUS):
        self.map = occupancy
        self.band = int(np.floor((clearance - occupancy.cell_size / 2) / occupancy.cell_size + 1e-9))
        self.reach = (occupancy.centre - self.band) // occupancy.cells_per_metre - 1  # nodes -reach..reach fit
        self.collided: set[tuple[int, int, int]] = set()  # (node f, node r, direction) moves that bumped
        self.visited: tuple[int, int, int, int] | None = None  # (f min, f max, r min, r max) of planned-from nodes

    def record_collision(self, node: tuple[int, int], direction: int) -> None:
        """A FORWARD from ``node`` along ``direction`` (quarter turns left) did not move: never plan it
        again, in either direction."""
        step = LATTICE_STEPS[direction % 4]
        self.collided.add((node[0], node[1], direction % 4))
        self.collided.add((node[0] + int(step[0]), node[1] + int(step[1]), (direction + 2) % 4))

    def plan(self, pose: np.ndarray, goal_point: np.ndarray) -> Plan:
        """The first action of a shortest path from ``pose`` to the reachable node nearest ``goal_point``
        (start frame, metres); of equally near nodes, the cheapest to reach."""
        goal_point = np.asarray(goal_point, dtype=np.float64)
        box, cost, predecessors = self._search(pose, goal_point[None])
        shape = (box[1] - box[0] + 1, box[3] - box[2] + 1, 4)
        node_cost = cost.reshape(shape).min(axis=2)
        nf, nr = np.meshgrid(np.arange(box[0], box[1] + 1), np.arange(box[2], box[3] + 1), indexing="ij")
        miss = np.where(np.isfinite(node_cost), np.hypot(nf - goal_point[0], nr - goal_point[1]), np.inf)
        near = miss <= miss.min() + 1e-9  # the agent's own node is always reachable
        gf, gr = np.unravel_index(np.lexsort((miss.ravel(), np.where(near, node_cost, np.inf).ravel()))[0], miss.shape)
        goal_state = np.ravel_multi_index((gf, gr, int(cost.reshape(shape)[gf, gr].argmin())), shape)
        path = self._path(predecessors, int(goal_state), shape, box)
        action = STOP if len(path) == 1 else _action(path[0], path[1])
        moves = sum(a[:2] != b[:2] for a, b in zip(path, path[1:], strict=False))
        return Plan(action, (int(box[0] + gf), int(box[2] + gr)), path, float(moves))

    def reachable(self, pose: np.ndarray, nodes: np.ndarray) -> np.ndarray:
        """(K,) bool: whether a path on the map leads from ``pose`` to each of the lattice ``nodes`` (K, 2)
        (start frame); nodes beyond the map's reach are not reachable."""
        nodes = np.asarray(nodes, dtype=np.int64).reshape(-1, 2)
        inside = (np.abs(nodes) <= self.reach).all(axis=1)
        box, cost, _ = self._search(pose, nodes[inside].astype(np.float64), with_paths=False)
        node_cost = cost.reshape(box[1] - box[0] + 1, box[3] - box[2] + 1, 4).min(axis=2)
        found = np.zeros(len(nodes), dtype=bool)
        found[inside] = np.isfinite(node_cost[nodes[inside, 0] - box[0], nodes[inside, 1] - box[2]])
        return found

    def _search(self, pose: np.ndarray, goal_points: np.ndarray, with_paths: bool = True
                ) -> tuple[tuple[int, int, int, int], np.ndarray, np.ndarray | None]:
        """Dijkstra from ``pose`` over the box that holds ``goal_points`` (K, 2): the box, the cost of every
        (node, heading) state in it (flat, inf where unreachable) and the predecessors (if ``with_paths``)."""
        f, r, heading = lattice_pose(pose)
        if max(abs(f), abs(r)) > self.reach:
            raise SavibenchError(f"pose ({f}, {r}) is beyond the map's {self.reach} m; make the map larger.")
        self._visit(f, r)
        box = self._box(goal_points)
        found = dijkstra(self._graph(self._free_moves(box)), indices=self._state(box, f, r, heading),
                         return_predecessors=with_paths)
        return (box, *found) if with_paths else (box, found, None)

    def _visit(self, f: int, r: int) -> None:
        v = self.visited or (f, f, r, r)
        self.visited = (min(v[0], f), max(v[1], f), min(v[2], r), max(v[3], r))

    def _box(self, goal_points: np.ndarray) -> tuple[int, int, int, int]:
        """Node bounds (f min, f max, r min, r max) holding the map's explored cells, the visited nodes and
        the goal points (K, 2), widened by BOX_MARGIN and clipped to the map."""
        lo = [self.visited[0], self.visited[2]]
        hi = [self.visited[1], self.visited[3]]
        goals = np.clip(np.rint(goal_points), -self.reach, self.reach).astype(int).reshape(-1, 2)
        if len(goals):
            lo = [min(lo[0], int(goals[:, 0].min())), min(lo[1], int(goals[:, 1].min()))]
            hi = [max(hi[0], int(goals[:, 0].max())), max(hi[1], int(goals[:, 1].max()))]
        if self.map.bounds is not None:
            per, c = self.map.cells_per_metre, self.map.centre
            a0, a1, b0, b1 = self.map.bounds
            lo = [min(lo[0], (a0 - c) // per), min(lo[1], (b0 - c) // per)]
            hi = [max(hi[0], -((c - a1) // per)), max(hi[1], -((c - b1) // per))]
        lo = [max(-self.reach, x - BOX_MARGIN) for x in lo]
        hi = [min(self.reach, x + BOX_MARGIN) for x in hi]
        return lo[0], hi[0], lo[1], hi[1]

    def _free_moves(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """(F, R, 4) bool over the box's nodes: whether FORWARD along each direction may be planned."""
        f0, f1, r0, r1 = box
        per, c, w = self.map.cells_per_metre, self.map.centre, self.band
        a_lo, b_lo = c + f0 * per - w, c + r0 * per - w  # the obstacle window's first cell
        window = self.map.obstacle[a_lo:c + f1 * per + w + 1, b_lo:c + r1 * per + w + 1]
        table = np.zeros((window.shape[0] + 1, window.shape[1] + 1), dtype=np.int32)
        table[1:, 1:] = window.cumsum(axis=0).cumsum(axis=1)  # summed-area table: obstacles in any rectangle

        def clear(a0, a1, b0, b1):  # no obstacle cell in window rows a0..a1, columns b0..b1 (inclusive)
            return (table[a1 + 1, b1 + 1] - table[a0, b1 + 1] - table[a1 + 1, b0] + table[a0, b0]) == 0

        nf, nr = np.meshgrid(np.arange(f1 - f0 + 1), np.arange(r1 - r0 + 1), indexing="ij")
        a, b = nf * per + w, nr * per + w  # each node's cell in the window
        # a move's swept band: from one node's cell to the next, widened by the band on every side
        along_f = clear(a[:-1] - w, a[1:] + w, b[:-1] - w, b[:-1] + w)  # (F-1, R): node (i, j) <-> (i+1, j)
        along_r = clear(a[:, :-1] - w, a[:, :-1] + w, b[:, :-1] - w, b[:, 1:] + w)  # (F, R-1): (i, j) <-> (i, j+1)
        moves = np.zeros((*nf.shape, 4), dtype=bool)
        moves[:-1, :, 0], moves[1:, :, 2] = along_f, along_f
        moves[:, 1:, 1], moves[:, :-1, 3] = along_r, along_r
        for cf, cr, direction in self.collided:
            if f0 <= cf <= f1 and r0 <= cr <= r1:
                moves[cf - f0, cr - r0, direction] = False
        return moves

    @staticmethod
    def _graph(moves: np.ndarray) -> csr_matrix:
        """The (node, heading) state graph: turns everywhere, FORWARD where ``moves`` allows it."""
        shape = moves.shape
        states = np.arange(moves.size).reshape(shape)
        nf, nr, heading = np.indices(shape)
        sources, targets, costs = [], [], []
        for turn in (1, -1):  # TURN_LEFT, TURN_RIGHT
            sources.append(states.ravel())
            targets.append(states[nf, nr, (heading + turn) % 4].ravel())
            costs.append(np.full(moves.size, TURN_COST))
        steps = LATTICE_STEPS[heading[moves]]
        sources.append(states[moves])
        targets.append(states[nf[moves] + steps[:, 0], nr[moves] + steps[:, 1], heading[moves]])
        costs.append(np.ones(len(steps)))
        return csr_matrix((np.concatenate(costs), (np.concatenate(sources), np.concatenate(targets))),
                          shape=(moves.size, moves.size))

    @staticmethod
    def _state(box: tuple[int, int, int, int], f: int, r: int, heading: int) -> int:
        return int(np.ravel_multi_index((f - box[0], r - box[2], heading), (box[1] - box[0] + 1,
                                                                           box[3] - box[2] + 1, 4)))

    @staticmethod
    def _path(predecessors: np.ndarray, goal_state: int, shape: tuple, box: tuple) -> list[tuple[int, int, int]]:
        states = [goal_state]
        while predecessors[states[-1]] >= 0:
            states.append(int(predecessors[states[-1]]))
        nf, nr, heading = np.unravel_index(np.array(states[::-1]), shape)
        return [(int(box[0] + a), int(box[2] + b), int(h)) for a, b, h in zip(nf, nr, heading, strict=True)]


def _action(here: tuple[int, int, int], there: tuple[int, int, int]) -> int:
    """The action that takes lattice state ``here`` to the adjacent state ``there``."""
    if here[:2] != there[:2]:
        return MOVE_FORWARD
    return TURN_LEFT if there[2] == (here[2] + 1) % 4 else TURN_RIGHT


class Navigator:
    """Map, collision memory and planner of one episode: ``step(depth, pose, goal_point)`` maps the view,
    remembers a FORWARD that did not move, replans, and returns the :class:`Plan` whose first action it
    expects the agent to take (an agent that overrides it may only STOP, which ends the episode). ``observe``
    and ``plan`` are its two halves, for an agent that plans only on some steps (AV-WaN's waypoints); a plan
    whose action is not taken must be followed by another ``plan`` before the next ``observe``.

    With ``reuse_paths`` the rest of the last path is kept, without a search, while the agent walks along it
    towards the same goal point and no obstacle cell appeared within ``clearance`` of its moves and no move
    collided: still a shortest path (a part of one is one), though of equal ones maybe not the one a new search
    would pick, so agents whose results are on the leaderboards plan afresh."""

    def __init__(self, half_extent: float = MAP_HALF_EXTENT, cell_size: float = CELL_SIZE, reuse_paths: bool = False):
        self.map = OccupancyMap(half_extent, cell_size)
        self.planner = LatticePlanner(self.map)
        self.collisions = 0
        self.reuse_paths = reuse_paths
        self._last: tuple[tuple[int, int, int], int] | None = None  # (lattice state, planned action) last step
        self._kept: tuple[tuple[float, float], Plan] | None = None  # (goal point, plan) a reused path continues
        self._fresh: list[np.ndarray] = []  # obstacle cells mapped since the kept plan

    def observe(self, depth: np.ndarray, pose: np.ndarray) -> None:
        """Map the view ``depth`` seen from ``pose``, after noticing whether the last planned FORWARD moved."""
        here = lattice_pose(pose)
        if self._last is not None and self._last[1] == MOVE_FORWARD and self._last[0][:2] == here[:2]:
            self.planner.record_collision(here[:2], self._last[0][2])
            self.collisions += 1
            self._kept = None
        self._last = None
        fresh = self.map.add_view(depth, pose)
        if self._kept is not None and len(fresh):
            self._fresh.append(fresh)

    def plan(self, pose: np.ndarray, goal_point: np.ndarray) -> Plan:
        """The plan towards ``goal_point`` (start frame, metres) from ``pose``; its action is taken to be taken."""
        here = lattice_pose(pose)
        goal = (float(goal_point[0]), float(goal_point[1]))
        plan = self._continued(here, goal) if self.reuse_paths else None
        if plan is None:
            plan = self.planner.plan(pose, goal_point)
        self._kept, self._fresh = (goal, plan) if self.reuse_paths else None, []
        self._last = (here, plan.action)
        return plan

    def _continued(self, here: tuple[int, int, int], goal: tuple[float, float]) -> Plan | None:
        """The kept plan one state on, if the agent took its first action and its moves are still clear."""
        if self._kept is None or self._kept[0] != goal:
            return None
        path = self._kept[1].path[1:]
        if len(path) < 2 or path[0] != here or not self._clear(path):
            return None
        moves = sum(a[:2] != b[:2] for a, b in zip(path, path[1:], strict=False))
        return Plan(_action(path[0], path[1]), self._kept[1].goal_node, path, float(moves))

    def _clear(self, path: list[tuple[int, int, int]]) -> bool:
        """Whether no obstacle cell mapped since the kept plan lies in the swept band of the path's moves."""
        if not self._fresh:
            return True
        cells = np.concatenate(self._fresh)
        per, centre, band = self.map.cells_per_metre, self.map.centre, self.planner.band
        for a, b in zip(path, path[1:], strict=False):
            if a[:2] == b[:2]:
                continue
            (f0, f1), (r0, r1) = sorted((a[0], b[0])), sorted((a[1], b[1]))
            inside = ((cells[:, 0] >= centre + f0 * per - band) & (cells[:, 0] <= centre + f1 * per + band)
                      & (cells[:, 1] >= centre + r0 * per - band) & (cells[:, 1] <= centre + r1 * per + band))
            if inside.any():
                return False
        return True

    def step(self, depth: np.ndarray, pose: np.ndarray, goal_point: np.ndarray) -> Plan:
        """This step's plan towards ``goal_point`` (start frame, metres) from ``pose`` after viewing ``depth``."""
        self.observe(depth, pose)
        return self.plan(pose, goal_point)
