"""AV-WaN's waypoints: an egocentric 9x9 action map at 1 m, the planner walking to the chosen waypoint, and the
map crops the policy reads at each decision.

*Actions.* Waypoint ``k`` (0..80) is cell (k // 9, k % 9) of a 9x9 grid of lattice nodes around the agent,
laid out as :func:`savibench.mapping.egocentric_cells` lays out a crop: row 0 is 4 m ahead, column 8 is 4 m
to the right, and the centre, :data:`STOP_WAYPOINT`, is the agent's own node and means STOP.

*The mask* (:data:`WAYPOINT_MASK`, (81,) bool, True where allowed): AV-WaN masks waypoints where its map has
an obstacle, unexplored counting as free. Here a waypoint is allowed when the lattice planner finds a path to
its node on the agent's own map (unexplored free); a node with an obstacle within the agent's radius is never
reachable, so this masks every waypoint AV-WaN masks and also the free ones walled off from the agent
(savibench's choice: such a waypoint would end its option before the first env step, and evaluation would
then ask the policy again on the same observation, possibly for ever). The centre is always allowed.

*The option* (:class:`WaypointWalker`): the planner walks towards the waypoint's node for at most
:data:`MAX_OPTION_STEPS` env steps and the option ends before acting once the agent stands on it (arrival),
once the map no longer lets the planner reach it (unreachable, from the second step on; AV-WaN checks it
there too), or with the episode. STOP is one env step that ends the episode.

*Policy inputs at a decision* (:meth:`WaypointWalker.features`, sizes per training preset in
:data:`MAP_SIZES`): ``geometric_map`` (C, C) int8 cell states (UNEXPLORED 0, FREE 1, OBSTACLE 2) of the 0.1 m
occupancy map around the agent turned to its heading, each input cell the maximum of ``geometric_pool`` x
``geometric_pool`` map cells (an obstacle anywhere in it wins, then free); ``acoustic_map`` (20, 20) float32
intensities of the 1 m acoustic map, turned the same way; and the mask. ``paper`` takes SS's 400 x 400 crop
(40 m) unpooled; ``cpu`` takes 20 m pooled to 100 x 100 (0.2 m cells), a sixteenth of the input cells.

Each walker maps every observation it is shown once (keyed by the pose's step count), so the env's option
loop and an agent's ``act`` may show it the same observation at a decision and at the option's first step.
It also counts the *temporal gap*: the sounding steps on which the policy was not asked (AV-WaN sees the
audio only at decisions).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from savibench.errors import unknown
from savibench.mapping import AcousticMap, Navigator, egocentric_cells, lattice_pose, received_intensity
from savibench.planning import STOP, TURN_LEFT

WAYPOINT_GRID = 9  # waypoints per side of the action map, 1 m apart
NUM_WAYPOINTS = WAYPOINT_GRID**2
STOP_WAYPOINT = NUM_WAYPOINTS // 2  # the centre: the agent's own node
MAX_OPTION_STEPS = 10  # env steps a waypoint may take
GEOMETRIC_MAP, ACOUSTIC_MAP, WAYPOINT_MASK = "geometric_map", "acoustic_map", "waypoint_mask"
FEATURE_KEYS = (GEOMETRIC_MAP, ACOUSTIC_MAP, WAYPOINT_MASK)
WALKER_OBSERVATIONS = ("depth", "pose", "spectrogram")  # what a walker reads each env step


@dataclass(frozen=True)
class MapSizes:
    """The map crops of a training preset."""

    geometric_cells: int  # side of the geometric crop in 0.1 m cells of the occupancy map
    geometric_pool: int  # map cells per input cell along each side
    acoustic_cells: int  # side of the acoustic crop in 1 m cells

    @property
    def geometric_input(self) -> int:
        """Side of the geometric map input in cells."""
        return self.geometric_cells // self.geometric_pool


MAP_SIZES = {"paper": MapSizes(400, 1, 20), "cpu": MapSizes(200, 2, 20)}


def map_sizes(preset: str) -> MapSizes:
    """The map crops of training preset ``preset``."""
    if preset not in MAP_SIZES:
        raise unknown("training preset", preset, MAP_SIZES)
    return MAP_SIZES[preset]


def waypoint_nodes(pose: np.ndarray) -> np.ndarray:
    """(81, 2) start-frame lattice nodes of the waypoints around the agent at ``pose``, in action order."""
    f, r, _ = lattice_pose(pose)
    snapped = np.array([f, r, pose[2]], dtype=np.float64)
    return egocentric_cells(snapped, WAYPOINT_GRID, 1.0, 0, 1)[0]


def pooled_states(states: np.ndarray, pool: int) -> np.ndarray:
    """(S, S) cell states -> (S // pool, S // pool): the largest state of each block (OBSTACLE > FREE >
    UNEXPLORED)."""
    if pool == 1:
        return states
    side = states.shape[0] // pool
    blocks = [states[i : side * pool : pool, j : side * pool : pool] for i in range(pool) for j in range(pool)]
    return functools.reduce(np.maximum, blocks)  # the blocks' maximum, one strided slice per offset (fast)


class WaypointWalker:
    """One episode of an AV-WaN agent: its geometric and acoustic maps, its planner and the running option."""

    def __init__(self, sizes: MapSizes):
        self.sizes = sizes
        self.navigator = Navigator(reuse_paths=True)
        self.acoustic = AcousticMap()
        self.waypoint: int | None = None  # the running option's waypoint; None: the policy must decide
        self.target: tuple[int, int] | None = None  # its node in the start frame
        self.option_steps = 0
        self.sounding = False  # whether the last observation sounded
        self.sounding_steps = 0  # env steps acted on a sounding observation
        self.sounding_decisions = 0  # ... of which the policy decided on
        self._seen_step = -1

    def observe(self, depth: np.ndarray, pose: np.ndarray, spectrogram: np.ndarray) -> None:
        """Map one env step's observation (once: a step already seen is skipped)."""
        step = int(np.rint(pose[3]))
        if step == self._seen_step:
            return
        self._seen_step = step
        self.navigator.observe(depth, pose)
        intensity = received_intensity(spectrogram)
        self.sounding = intensity > 0
        self.acoustic.add(pose, intensity)

    def features(self, pose: np.ndarray) -> dict[str, np.ndarray]:
        """The policy inputs at a decision from ``pose`` (see the module docstring)."""
        sizes = self.sizes
        geometric = self.navigator.map.egocentric_crop(pose, sizes.geometric_cells)
        mask = self.navigator.planner.reachable(pose, waypoint_nodes(pose))
        mask[STOP_WAYPOINT] = True
        return {GEOMETRIC_MAP: pooled_states(geometric, sizes.geometric_pool),
                ACOUSTIC_MAP: self.acoustic.egocentric_crop(pose, sizes.acoustic_cells), WAYPOINT_MASK: mask}

    def begin(self, waypoint: int, pose: np.ndarray) -> None:
        """Start walking to ``waypoint`` (an action index) chosen at ``pose``."""
        self.waypoint = int(waypoint)
        node = waypoint_nodes(pose)[self.waypoint]
        self.target = (int(node[0]), int(node[1]))
        self.option_steps = 0

    def next_action(self, pose: np.ndarray) -> int | None:
        """The env action at ``pose`` (after :meth:`observe` of its step), or None if the option has ended
        (arrived, unreachable, out of steps, or none running): the policy must decide."""
        action = self._option_action(pose)
        if action is None:
            self.waypoint = self.target = None
            return None
        if self.sounding:
            self.sounding_steps += 1
            self.sounding_decisions += self.option_steps == 0
        self.option_steps += 1
        return action

    def _option_action(self, pose: np.ndarray) -> int | None:
        if self.waypoint is None:
            return None
        if self.waypoint == STOP_WAYPOINT:
            return STOP
        if self.option_steps >= MAX_OPTION_STEPS or lattice_pose(pose)[:2] == self.target:
            return None
        plan = self.navigator.plan(pose, np.asarray(self.target, dtype=np.float64))
        if self.option_steps == 0:
            # The mask allowed only reachable waypoints, so the plan moves; turning looks around if it cannot.
            return TURN_LEFT if plan.action == STOP else plan.action
        return plan.action if plan.goal_node == self.target else None


class WaypointController:
    """AV-WaN's :class:`~savibench.train.options.OptionController` over ``num_envs`` env slots: decisions are
    waypoint indices, the features are :data:`FEATURE_KEYS`."""

    max_env_steps = MAX_OPTION_STEPS

    def __init__(self, num_envs: int, sizes: MapSizes):
        self.sizes = sizes
        self.walkers = [WaypointWalker(sizes) for _ in range(num_envs)]

    def reset(self, env: int) -> None:
        """A new episode in slot ``env``: blank maps, no option."""
        self.walkers[env] = WaypointWalker(self.sizes)

    def _observe(self, envs: list[int], observations: dict[str, np.ndarray]) -> None:
        for k, env in enumerate(envs):
            self.walkers[env].observe(*(observations[key][k] for key in WALKER_OBSERVATIONS))

    def begin(self, envs: list[int], decisions: np.ndarray, observations: dict[str, np.ndarray]) -> None:
        """Start walking to the chosen waypoints."""
        self._observe(envs, observations)
        for k, env in enumerate(envs):
            self.walkers[env].begin(int(decisions[k]), observations["pose"][k])

    def next_actions(self, envs: list[int], observations: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        """Each listed env's action, and whether its option ended before acting (its action is then STOP, unused)."""
        self._observe(envs, observations)
        actions = [self.walkers[env].next_action(observations["pose"][k]) for k, env in enumerate(envs)]
        ended = np.array([action is None for action in actions], dtype=bool)
        return np.array([STOP if action is None else action for action in actions], dtype=np.int64), ended

    def features(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every env's map crops and waypoint mask, batched (N, ...)."""
        envs = list(range(len(self.walkers)))
        self._observe(envs, observations)
        each = [self.walkers[env].features(observations["pose"][env]) for env in envs]
        return {key: np.stack([features[key] for features in each]) for key in FEATURE_KEYS}
