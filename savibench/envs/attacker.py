"""Sound attackers for the adversarial task (after Yu et al., ICLR 2022): a second sound source that
walks the navigation grid and plays distractor sounds at a gain within a budget.

An attacker is a callable ``attacker(state, previous) -> AttackerState`` that
:class:`~savibench.envs.core.NavigationBatch` calls once when an episode starts (``previous`` is
None) and once after every navigator step; the batch mixes the returned source into what the
navigator hears. Like a distractor, it sounds only while the target sounds. It changes no task
rule: moves, rewards and metrics are the navigator's alone, so replaying actions needs no attacker.

Gain 1.0 is the level of the target's clip. The budget bounds the mean gain: after the steps
0..t of an episode the gains summed so far never exceed ``budget * (t + 1)``, and no single step
is louder than ``peak_gain``. Saved budget carries over, so an attacker may stay quiet and then
shout.

Two attackers share these rules. :class:`ScriptedAttacker` is the task's fixed opponent, the
same for every agent so that scores compare. :class:`CommandedAttacker` obeys an action set from
outside (the PettingZoo env's ``"attacker"`` agent).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from savibench.envs.core import DISTRACTOR_HEIGHT, EpisodeState
from savibench.errors import SavibenchError
from savibench.sim.scene import Scene

GAIN_BUDGET = 1.0  # mean gain per step, relative to the target clip's level
PEAK_GAIN = 2.0  # the loudest a single step may be
STAY, FORWARD, TURN_LEFT, TURN_RIGHT, BACKWARD = range(5)
MOVE_NAMES = ("STAY", "FORWARD", "TURN_LEFT", "TURN_RIGHT", "BACKWARD")
STANDOFF = 1.0  # m: the scripted attacker stops once this close (geodesic) to the navigator


@dataclass(frozen=True)
class AttackerState:
    """The attacker at one step of an episode: where it stands, what it plays and how loud."""

    node: int
    heading: int  # 0 faces +x, 1 +y, 2 -x, 3 -y, as the navigator's
    position: tuple[float, float, float]  # source xyz (m), DISTRACTOR_HEIGHT above the node
    distractor: str  # name of the distractor sound played at this step
    clip_id: str  # that sound's clip id in the env's audio renderer
    window_index: int  # window of the clip (episode offset + step; the renderer wraps it)
    gain: float  # this step's gain, within the budget
    spent: float  # gains summed over steps 0..step of the episode
    budget_left: float  # budget * (step + 1) - spent: budget saved so far
    step: int  # the navigator's step count this state belongs to


def move(scene: Scene, node: int, heading: int, action: int) -> tuple[int, int]:
    """(node, heading) after one attacker move: STAY, FORWARD, TURN_LEFT, TURN_RIGHT or BACKWARD.

    Moves follow the navigation grid (a blocked move leaves the node); BACKWARD keeps the heading.
    """
    if action == FORWARD:
        return scene.forward(node, heading), heading
    if action == TURN_LEFT:
        return node, (heading + 1) % 4
    if action == TURN_RIGHT:
        return node, (heading - 1) % 4
    if action == BACKWARD:
        return scene.forward(node, (heading + 2) % 4), heading
    if action == STAY:
        return node, heading
    raise SavibenchError(f"attacker move {action!r} is out of range; allowed: "
                         + ", ".join(f"{k} {name}" for k, name in enumerate(MOVE_NAMES)) + ".")


class SoundAttacker(ABC):
    """The shared rules; a subclass picks the pose, the distractor and the requested gain each step.

    ``distractors`` are the sound names it may play, ``register_clip(name)`` returns the clip id
    of a distractor in the env's audio renderer (registering it on first use).
    """

    def __init__(self, distractors: Sequence[str], register_clip: Callable[[str], str],
                 budget: float = GAIN_BUDGET, peak_gain: float = PEAK_GAIN):
        if not distractors:
            raise SavibenchError("a sound attacker needs at least one distractor sound; use a task with "
                                 "distractors (e.g. 'adversarial').")
        if not 0 <= budget <= peak_gain:
            raise SavibenchError(f"attacker budget {budget} must lie in 0..peak_gain ({peak_gain}).")
        self.distractors = list(distractors)
        self.register_clip = register_clip
        self.budget = budget
        self.peak_gain = peak_gain

    def __call__(self, s: EpisodeState, previous: AttackerState | None) -> AttackerState:
        """The attacker's state for the navigator's current step (``previous`` is None at reset)."""
        node, heading, index, requested = self.choose(s, previous)
        spent_before = previous.spent if previous is not None else 0.0
        allowance = self.budget * (s.steps + 1) - spent_before
        gain = float(min(max(requested, 0.0), self.peak_gain, max(allowance, 0.0)))
        name = self.distractors[index % len(self.distractors)]
        x, y, _ = s.scene.node_positions[node]
        return AttackerState(node=node, heading=heading, position=(float(x), float(y), DISTRACTOR_HEIGHT),
                             distractor=name, clip_id=self.register_clip(name),
                             window_index=s.episode.offset + s.steps, gain=gain, spent=spent_before + gain,
                             budget_left=allowance - gain, step=s.steps)

    def start_pose(self, s: EpisodeState) -> tuple[int, int]:
        """Where an attacker starts: the episode's distractor node, facing +x."""
        node = s.episode.distractor_position_index
        if node is None:
            raise SavibenchError(f"episode {s.episode.episode_id} has no distractor node for the attacker to start "
                                 "at; use a task with distractors.")
        return int(node), 0

    def first_distractor(self, s: EpisodeState) -> int:
        """Index of the episode's own distractor sound in :attr:`distractors` (0 when it has another)."""
        name = s.episode.distractor_sound_id
        return self.distractors.index(name) if name in self.distractors else 0

    @abstractmethod
    def choose(self, s: EpisodeState, previous: AttackerState | None) -> tuple[int, int, int, float]:
        """(node, heading, distractor index, requested gain) for this step."""


class ScriptedAttacker(SoundAttacker):
    """The adversarial task's fixed attacker; it uses no randomness.

    It starts at the episode's distractor node playing the episode's distractor sound (so it is
    the distractor task's distractor come alive) and then, at step t:

    - moves one node along a shortest path towards the navigator (ties: lowest heading index), and
      stays put once within ``STANDOFF`` (1 m geodesic); the navigator may still walk onto its node;
    - plays distractor ``(first + t) mod n`` of the task's distractor split, ``first`` being the
      episode's own distractor;
    - at gain ``budget * 0.5 * (1 + sin(t / 5))``, which never exceeds the budget, so the mean gain
      stays near half the budget.

    Its states are therefore a function of the episode and the navigator's poses alone.
    """

    def choose(self, s: EpisodeState, previous: AttackerState | None) -> tuple[int, int, int, float]:
        """The scripted pose, sound and gain (see the class docstring)."""
        if previous is None:
            node, heading = self.start_pose(s)
        else:
            node, heading = self._towards(s.scene, previous.node, previous.heading, s.node)
        gain = self.budget * 0.5 * (1.0 + math.sin(s.steps / 5.0))
        return node, heading, self.first_distractor(s) + s.steps, gain

    @staticmethod
    def _towards(scene: Scene, node: int, heading: int, target: int) -> tuple[int, int]:
        distance = scene.distances[:, target]
        if distance[node] <= STANDOFF:
            return node, heading
        ahead = scene.forward_table[node]
        options = [(distance[ahead[h]], h) for h in range(4) if ahead[h] >= 0 and distance[ahead[h]] < distance[node]]
        if not options:
            return node, heading
        _, best = min(options)
        return int(ahead[best]), best


class CommandedAttacker(SoundAttacker):
    """An attacker steered from outside: set :attr:`command` = (move, distractor index, gain level)
    before each navigator step. ``gain_levels`` are the gains a level index stands for; a request
    above the budget's allowance is cut down to it. At reset it stands at the start pose, silent."""

    def __init__(self, distractors: Sequence[str], register_clip: Callable[[str], str],
                 budget: float = GAIN_BUDGET, peak_gain: float = PEAK_GAIN, gain_levels: int = 5):
        super().__init__(distractors, register_clip, budget, peak_gain)
        if gain_levels < 2:
            raise SavibenchError(f"gain_levels must be at least 2 (silent and loudest), got {gain_levels}.")
        self.gain_levels = np.linspace(0.0, peak_gain, gain_levels)
        self.command: tuple[int, int, int] = (STAY, 0, 0)

    def choose(self, s: EpisodeState, previous: AttackerState | None) -> tuple[int, int, int, float]:
        """The pose after the commanded move, the commanded sound and gain level."""
        if previous is None:
            node, heading = self.start_pose(s)
            return node, heading, self.first_distractor(s), 0.0
        action, index, level = (int(v) for v in self.command)
        if not 0 <= index < len(self.distractors) or not 0 <= level < len(self.gain_levels):
            raise SavibenchError(f"attacker command {self.command!r} is out of range: distractor index in "
                                 f"0..{len(self.distractors) - 1}, gain level in 0..{len(self.gain_levels) - 1}.")
        node, heading = move(s.scene, previous.node, previous.heading, action)
        return node, heading, index, float(self.gain_levels[level])
