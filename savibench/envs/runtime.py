"""What a running task needs besides the state machine: episodes, scenes, sounds and acoustics.

:class:`TaskRuntime` resolves a task (and an optional split override, used for training) to its
episode list, loads scenes on demand, registers the clips the task plays and answers RIR requests
from the acoustics model. Envs built on the same runtime share its caches.
"""

from __future__ import annotations

from savibench.episodes import (
    EPISODE_COUNTS,
    Episode,
    episodes_path,
    generate_episodes,
    load_episodes,
    save_episodes,
)  # fmt: skip
from savibench.errors import SavibenchError
from savibench.sim import acoustics
from savibench.sim.audio import AudioRenderer
from savibench.sim.presets import check_split
from savibench.sim.scene import Scene, load_scene_by_id
from savibench.sim.sounds import SoundBank, load_sound_bank
from savibench.tasks import Task, load_task


class TaskRuntime:
    """Episodes, scenes, clips and RIRs of one task on one split."""

    def __init__(self, task: str | Task = "unheard", split: str | None = None, episodes: list[Episode] | None = None,
                 sound_bank: str | None = None, sound_seed: int = 0, episode_count: int | None = None):
        self.task = task if isinstance(task, Task) else load_task(task)
        self.split = check_split(split) if split else self.task.scene_split
        # Training and validation hear their own split's clips and distractors; the test split hears the task's.
        self.sound_split = self.task.sound_split if self.split == self.task.scene_split else self.split
        self.distractor_split = None
        if self.task.has_distractor:
            self.distractor_split = self.task.distractors if self.split == self.task.scene_split else self.split
        self._sound_bank, self._sound_seed, self._bank = sound_bank, sound_seed, None
        self.episodes = episodes if episodes is not None else self._episodes(episode_count)
        if not self.episodes:
            raise SavibenchError(f"task {self.task.name!r} on split {self.split!r} has no episodes.")
        self.by_id = {e.episode_id: e for e in self.episodes}
        self.scenes: dict[str, Scene] = {}
        self.audio = AudioRenderer(rir_for=self.rir)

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
        path = episodes_path(preset, self.split, f"{variant}-{count}")
        if path.exists():
            return load_episodes(path)[0]
        names = self.bank.distractor_names(self.distractor_split) if self.distractor_split else None
        episodes, meta = generate_episodes(self.split, preset, count, distractors=names, variant=variant)
        save_episodes(path, episodes, meta)
        return episodes

    def episode(self, episode_id: str) -> Episode:
        """The episode with this id, or a one-line error."""
        if episode_id not in self.by_id:
            raise SavibenchError(f"unknown episode id {episode_id!r} for task {self.task.name!r} on split "
                                 f"{self.split!r}; ids look like {self.episodes[0].episode_id!r}.")
        return self.by_id[episode_id]

    def scene(self, scene_id: str) -> Scene:
        """A scene of this task, loaded once."""
        if scene_id not in self.scenes:
            self.scenes[scene_id] = load_scene_by_id(scene_id)
        return self.scenes[scene_id]

    def rir(self, key) -> object:
        """Binaural RIR for an audio key (scene id, source xyz, receiver node, heading)."""
        scene_id, source, node, heading = key
        return acoustics.binaural_rir(self.scene(scene_id), source, node, heading)

    def clip_ids(self, episode: Episode) -> tuple[str, str | None]:
        """Clip ids (registered on first use) of an episode's target and distractor sounds."""
        target = f"{episode.sound_id}/{self.sound_split}"
        if not self.audio.has_clip(target):
            self.audio.add_clip(target, self.bank.clip(episode.sound_id, self.sound_split))
        distractor = None
        if episode.distractor_sound_id is not None:
            distractor = f"distractor/{episode.distractor_sound_id}"
            if not self.audio.has_clip(distractor):
                self.audio.add_clip(distractor, self.bank.distractor(episode.distractor_sound_id))
        return target, distractor
