"""What a running task needs besides the state machine: episodes, scenes, sounds and acoustics.

:class:`TaskRuntime` resolves a task (and an optional split override, used for training) to its
episode list, loads scenes on demand, registers the clips the task plays and answers RIR requests
from the acoustics model. Envs built on the same runtime share its caches.

Two task options are resolved here. ``per_distractor_type`` (the matrix task) repeats the
distractor episodes once per distractor sound of the split, so that success can be read per goal
category x distractor type. ``attacker = "scripted"`` gives envs a :class:`ScriptedAttacker`,
which takes the place of the episode's static distractor.
"""

from __future__ import annotations

import contextlib
import hashlib
from dataclasses import replace

import numpy as np

from savibench.envs.attacker import ScriptedAttacker
from savibench.episodes import (
    EPISODE_COUNTS,
    Episode,
    episodes_path,
    generate_episodes,
    load_episodes,
    save_episodes,
)  # fmt: skip
from savibench.errors import SavibenchError
from savibench.progress import stage
from savibench.sim.acoustics import SceneAcoustics
from savibench.sim.audio import AudioRenderer
from savibench.sim.presets import SPLIT_SIZES, check_split
from savibench.sim.scene import Scene, load_scene_by_id, navigation_scene, parse_scene_id, scene_cache_path
from savibench.sim.sounds import SoundBank, load_sound_bank
from savibench.tasks import Task, load_task


def heard_split(task: Task, split: str) -> str:
    """The third of each clip that scene split ``split`` of ``task`` hears: training and validation hear
    their own split's clips (and distractors), the task's own split hears the task's."""
    return task.sound_split if split == task.scene_split else split


def heard_distractor_split(task: Task, split: str) -> str | None:
    """The distractor sounds scene split ``split`` of ``task`` hears (None when the task has none): the
    rule of :func:`heard_split`, with the task's ``distractors`` set on its own split."""
    if not task.has_distractor:
        return None
    return task.distractors if split == task.scene_split else split


def target_clip(audio: AudioRenderer, bank: SoundBank, category: str, sound_split: str) -> str:
    """The clip id of ``category``'s ``sound_split`` third in ``audio``, registered from ``bank`` on first use."""
    clip_id = f"{category}/{sound_split}"
    if not audio.has_clip(clip_id):
        audio.add_clip(clip_id, bank.clip(category, sound_split))
    return clip_id


def distractor_clip(audio: AudioRenderer, bank: SoundBank, name: str) -> str:
    """The clip id of distractor sound ``name`` in ``audio``, registered from ``bank`` on first use."""
    clip_id = f"distractor/{name}"
    if not audio.has_clip(clip_id):
        audio.add_clip(clip_id, bank.distractor(name))
    return clip_id


class TaskRuntime:
    """Episodes, scenes, clips and RIRs of one task on one split."""

    def __init__(self, task: str | Task = "unheard", split: str | None = None, episodes: list[Episode] | None = None,
                 sound_bank: str | None = None, sound_seed: int = 0, episode_count: int | None = None,
                 task_episodes: int | None = None):
        """``episodes`` is the final episode list (nothing is repeated); else ``episode_count`` episodes
        are generated (the task's count by default), each repeated once per distractor type on a
        ``per_distractor_type`` task. ``task_episodes`` is the alternative a results file allows: the
        length of the final list."""
        self.task = task if isinstance(task, Task) else load_task(task)
        self.split = check_split(split) if split else self.task.scene_split
        self.sound_split = heard_split(self.task, self.split)
        self.distractor_split = heard_distractor_split(self.task, self.split)
        if self.task.attacker != "none" and not self.task.has_distractor:
            raise SavibenchError(f"task {self.task.name!r} has attacker {self.task.attacker!r} but no distractor "
                                 "sounds for it to play; set 'distractors' in its task file.")
        self._sound_bank, self._sound_seed, self._bank = sound_bank, sound_seed, None
        if episodes is None:
            if task_episodes is not None:
                episode_count = self._base_count(task_episodes)
            episodes = self._episodes(episode_count)
            if self.repeats_per_type:
                episodes = [replace(e, episode_id=f"{e.episode_id}-{name}", distractor_sound_id=name)
                            for name in self.distractor_types() for e in episodes]
        self.episodes = episodes
        if not self.episodes:
            raise SavibenchError(f"task {self.task.name!r} on split {self.split!r} has no episodes.")
        self.by_id = {e.episode_id: e for e in self.episodes}
        self.scenes: dict[str, Scene] = {}
        self._navigation_scenes: dict[str, Scene] = {}
        self._acoustics: dict[str, SceneAcoustics] = {}
        self.audio = AudioRenderer(rir_for=self.rir, rirs_for=self.rirs)

    @property
    def bank(self) -> SoundBank:
        """The sound bank, loaded on first use (replaying actions needs none)."""
        if self._bank is None:
            self._bank = load_sound_bank(self._sound_bank, seed=self._sound_seed)
        return self._bank

    def _episodes(self, count: int | None) -> list[Episode]:
        preset = self.task.preset
        default = self.task.episodes if self.split == self.task.scene_split else EPISODE_COUNTS[preset][self.split]
        count = count or default
        variant = f"distractor-{self.distractor_split}" if self.distractor_split else "plain"
        path = episodes_path(preset, self.split, episodes_cache_key(variant, self.distractor_types(), count))
        if path.exists():
            return load_episodes(path)[0]
        scenes = min(count, SPLIT_SIZES[self.split])
        with stage(f"generating {count} {self.task.name} episodes ({preset} {self.split}, first use)",
                   scenes) as advance:
            episodes, meta = generate_episodes(self.split, preset, count, distractors=self.distractor_types() or None,
                                               variant=variant, on_scene=advance)
        save_episodes(path, episodes, meta)
        return episodes

    @property
    def repeats_per_type(self) -> bool:
        """Whether generated episodes are repeated per distractor type (a per-type task on its own split)."""
        return self.task.per_distractor_type and self.split == self.task.scene_split

    def distractor_types(self) -> list[str]:
        """The distractor sounds this runtime's episodes draw on (none without distractors), sorted."""
        return self.bank.distractor_names(self.distractor_split) if self.distractor_split else []

    def _base_count(self, task_episodes: int) -> int:
        repeats = len(self.distractor_types()) if self.repeats_per_type else 1
        if task_episodes < 1 or task_episodes % repeats:
            raise SavibenchError(f"task {self.task.name!r} cannot have {task_episodes} episodes: the count must be a "
                                 f"positive multiple of its {repeats} distractor types.")
        return task_episodes // repeats

    def episode(self, episode_id: str) -> Episode:
        """The episode with this id, or a one-line error."""
        if episode_id not in self.by_id:
            raise SavibenchError(f"unknown episode id {episode_id!r} for task {self.task.name!r} on split "
                                 f"{self.split!r}; ids look like {self.episodes[0].episode_id!r}.")
        return self.by_id[episode_id]

    def choose_episode(self, rng: np.random.Generator, episode_id: str | None = None) -> Episode:
        """The named episode, or one drawn uniformly with ``rng`` (what every env's reset does)."""
        if episode_id is not None:
            return self.episode(episode_id)
        return self.episodes[int(rng.integers(len(self.episodes)))]

    def scene(self, scene_id: str, views: bool = True) -> Scene:
        """A scene of this task, loaded once; ``views=False`` skips the pre-rendered views if not loaded."""
        if scene_id in self.scenes:
            return self.scenes[scene_id]
        if not views:
            if scene_id not in self._navigation_scenes:
                preset, split, index = parse_scene_id(scene_id)
                self._navigation_scenes[scene_id] = navigation_scene(split, index, preset)
            return self._navigation_scenes[scene_id]
        preset, split, index = parse_scene_id(scene_id)
        built = scene_cache_path(split, index, preset).exists()
        with contextlib.nullcontext() if built else stage(f"building scene {scene_id} (first use)"):
            self.scenes[scene_id] = load_scene_by_id(scene_id)
        return self.scenes[scene_id]

    def rir(self, key) -> object:
        """Binaural RIR for an audio key (scene id, source xyz, receiver node, heading[, gain]).

        An attacker's key carries its gain as a fifth element, which scales the RIR.
        """
        return self.rirs([key])[0]

    def rirs(self, keys) -> list:
        """:meth:`rir` for each of ``keys``, those of one scene rendered together."""
        by_scene: dict[str, list[int]] = {}
        for index, key in enumerate(keys):
            by_scene.setdefault(key[0], []).append(index)
        rirs: list = [None] * len(keys)
        for scene_id, indices in by_scene.items():
            requests = [keys[index][1:4] for index in indices]
            for index, rir in zip(indices, self.acoustics(scene_id).rirs(requests), strict=True):
                gain = keys[index][4:]
                rirs[index] = rir * gain[0] if gain else rir
        return rirs

    def acoustics(self, scene_id: str) -> SceneAcoustics:
        """The acoustic precomputation of a scene, loaded (or built and cached) once per runtime.

        Kept for every scene the task touches (about 0.3 MB each): training draws episodes from all
        59 train homes at once, so a small shared LRU would rebuild them over and over.
        """
        if scene_id not in self._acoustics:
            self._acoustics[scene_id] = SceneAcoustics.load(self.scene(scene_id))
        return self._acoustics[scene_id]

    def clip_ids(self, episode: Episode) -> tuple[str, str | None]:
        """Clip ids (registered on first use) of an episode's target and static distractor sounds.

        On a task with an attacker the attacker replaces the static distractor (None here).
        """
        target = target_clip(self.audio, self.bank, episode.sound_id, self.sound_split)
        distractor = None
        if episode.distractor_sound_id is not None and self.task.attacker == "none":
            distractor = self.distractor_clip(episode.distractor_sound_id)
        return target, distractor

    def distractor_clip(self, name: str) -> str:
        """The clip id of distractor sound ``name``, registered on first use."""
        return distractor_clip(self.audio, self.bank, name)

    def attacker(self) -> ScriptedAttacker | None:
        """A new scripted sound attacker for an env of this runtime, or None when the task has none."""
        if self.task.attacker == "none":
            return None
        return ScriptedAttacker(self.distractor_types(), self.distractor_clip)


def episodes_cache_key(variant: str, distractors: list[str], count: int) -> str:
    """The episode-cache variant of ``count`` generated episodes: distractor episodes draw their
    distractor from ``distractors``, so a bank with other distractor names gets its own file."""
    if not distractors:
        return f"{variant}-{count}"
    names = hashlib.sha256("\n".join(sorted(distractors)).encode()).hexdigest()[:8]
    return f"{variant}-{names}-{count}"
