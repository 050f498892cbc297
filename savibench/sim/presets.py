"""Scene presets: how big homes are and how many objects they hold.

Presets are calibrated by outcome (random-walk success, instances per category), not by room
count; ``savibench scenes stats`` measures those outcomes. Changing a number here changes the
scenes, so it also changes :data:`GENERATOR_VERSION`.
"""

from __future__ import annotations

from dataclasses import dataclass

from savibench.errors import unknown

GENERATOR_VERSION = "g4"
SPLIT_SIZES: dict[str, int] = {"train": 59, "val": 11, "test": 15}
SPLIT_SEED_BASE: dict[str, int] = {"train": 0, "val": 100_000, "test": 200_000}  # disjoint seeds


@dataclass(frozen=True)
class ScenePreset:
    """Parameters of one family of procedurally generated homes."""

    name: str
    width: tuple[int, int]  # home extent along x, metres (inclusive range)
    depth: tuple[int, int]  # home extent along y, metres
    max_room_area: int  # rooms larger than this are split further (m^2)
    min_room_side: int  # no room side shorter than this (m); hallways are 2 m wide
    corridors: int  # number of 2 m hallways carved through the home
    extra_door_probability: float  # chance that two adjacent rooms get a door beyond the spanning tree
    instance_scale: float  # multiplies the room priors' expected instance counts
    open_plan_share: float = 0.8  # share of homes whose living, dining, kitchen and hallways are zones of one area
    image_size: int = 64


PRESETS: dict[str, ScenePreset] = {
    "cpu": ScenePreset("cpu", width=(22, 26), depth=(16, 19), max_room_area=64, min_room_side=3,
                       corridors=1, extra_door_probability=0.15, instance_scale=0.7),
    "paper": ScenePreset("paper", width=(40, 46), depth=(28, 34), max_room_area=160, min_room_side=3,
                         corridors=2, extra_door_probability=0.15, instance_scale=0.45),
}  # fmt: skip


def get_preset(name: str) -> ScenePreset:
    """The preset called ``name``; a one-line error lists the allowed names otherwise."""
    if name not in PRESETS:
        raise unknown("preset", name, PRESETS)
    return PRESETS[name]


def check_split(split: str) -> str:
    """Validate a scene split name."""
    if split not in SPLIT_SIZES:
        raise unknown("split", split, SPLIT_SIZES)
    return split


def scene_seed(split: str, index: int) -> int:
    """The generator seed of scene ``index`` of ``split``; seeds of different splits never overlap."""
    check_split(split)
    return SPLIT_SEED_BASE[split] + index
