"""Offline datasets of labelled sounding steps, for the goal descriptor's supervised training.

The rule is the one of SoundSpaces' ``audiogoal_dataset.py`` (the paper's descriptor training data): in
each home of a split, a source object (a category drawn uniformly from those the home holds, then one of
its instances, as episode generation draws goals, so that the category prior matches the episodes'), a
receiver node drawn uniformly, a heading drawn from the four, and a 1-s window drawn uniformly from that
category's clip of the split's third (:func:`savibench.envs.runtime.heard_split`: the train third in train
homes, the val third in val homes, the task's on the test split). The spectrogram is rendered by the
env's own path (:class:`savibench.sim.audio.AudioRenderer` through the scene's
:class:`~savibench.sim.acoustics.SceneAcoustics`), so it holds the reverberation of the second before the
window exactly as the env's ``spectrogram`` observation does; it is stored as float16.

Labels per pair: ``category`` (index into :data:`~savibench.sim.semantics.CATEGORIES`), ``goal_offset``
(forward, rightward) in metres in the agent's frame, ``euclidean_distance`` and ``geodesic_distance``
(to the nearest view point) in metres: the env's privileged ``goal_vector`` and ``geodesic_distance``.
The pose is kept too (``scene_id``, ``node``, ``heading``, ``object_id``, ``window``).

*With a distractor* (``distractor=True``, the distractor task's data, for the location predictor that also
reads the target's one-hot category): every pair also hears one distractor sound of the split's distractor
set (:func:`savibench.envs.runtime.heard_distractor_split`), drawn uniformly, at a node drawn uniformly
among those at least ``MIN_DISTRACTOR_DISTANCE`` from the target's view points, as the distractor task's
episodes place it, playing the window the env plays with the target's (the same index, modulo its
length); the labels stay the target's. These draws come after the target's, so a plain dataset's pairs
are unchanged by the option; ``distractor_node`` and ``distractor_index`` (into the sorted distractor
set) are kept.

Storage: ``cache_dir()/datasets/audio/{key}/shard-00000.npz ...`` and ``manifest.json``, where ``key``
hashes everything the data depend on (this rule's version, the scene generator's and the acoustics'
versions, the sound bank's hash, preset, split, heard clips, seed, pairs, homes). Pairs are spread
evenly over the homes; a shard holds up to :data:`SHARD_PAIRS` pairs of one home and is drawn from its
own generator seeded by (seed, home, chunk), so shards are independent: each is written atomically and
checksummed, an interrupted build resumes by skipping the shards that are already there, and the same
arguments give byte-identical arrays.

Example::

    spec = AudioPairsSpec(split="train", pairs=20_000)
    build_audio_pairs(spec)                 # or `savibench data audio --split train --pairs 20000`
    data = load_audio_pairs(spec)           # AudioPairs of tensors
    batch = data.batch(torch.arange(256))   # {"spectrogram": (256, 65, 26, 2) float32, "category": ...}
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from savibench.envs.core import DISTRACTOR_HEIGHT, _heading_frame
from savibench.envs.runtime import distractor_clip, heard_distractor_split, heard_split, target_clip
from savibench.episodes import MIN_DISTRACTOR_DISTANCE, split_counts
from savibench.errors import SavibenchError
from savibench.sim.acoustics import ACOUSTICS_VERSION, SceneAcoustics
from savibench.sim.audio import AudioRenderer, SoundSource
from savibench.sim.cache import atomic_write_bytes, cache_dir, load_entry, save_entry
from savibench.sim.presets import GENERATOR_VERSION, SPLIT_SIZES, check_split, get_preset, scene_seed
from savibench.sim.scene import Scene, load_scene
from savibench.sim.sounds import SoundBank, load_sound_bank
from savibench.tasks import load_task

DATASET_VERSION = "audio-pairs-1"  # bump whenever the drawing rule or the stored arrays change
SHARD_PAIRS = 1024
RENDER_BATCH = 64  # pairs rendered at once: keeps the FFT buffers near 50 MB
MANIFEST = "manifest.json"
LABEL_KEYS = ("category", "goal_offset", "euclidean_distance", "geodesic_distance")

ShardProgress = Callable[[int, int, int, bool], None]  # (shards done, shards in all, pairs in the shard, skipped)


@dataclass(frozen=True)
class AudioPairsSpec:
    """Which dataset: ``pairs`` labelled sounding steps on ``split``'s homes of scene preset ``preset``.

    ``task`` only matters on the test split, whose heard clips it names (heard: train third, unheard:
    test third), and for ``distractor``, whose sounds it names there; ``homes`` keeps the first homes of the
    split only (quick runs and tests). ``distractor`` adds a distractor sound to every pair.
    """

    split: str
    pairs: int
    seed: int = 0
    task: str = "unheard"
    preset: str = "cpu"
    homes: int | None = None
    distractor: bool = False

    def __post_init__(self) -> None:
        check_split(self.split)
        get_preset(self.preset)
        load_task(self.task)
        if isinstance(self.pairs, bool) or not isinstance(self.pairs, int) or self.pairs < 1:
            raise SavibenchError(f"--pairs {self.pairs!r} must be a positive whole number of pairs, e.g. 20000.")
        if self.homes is not None and not 1 <= self.homes <= SPLIT_SIZES[self.split]:
            raise SavibenchError(f"--homes {self.homes} is out of range: split {self.split!r} has "
                                 f"{SPLIT_SIZES[self.split]} homes; pass 1..{SPLIT_SIZES[self.split]} or leave it out.")
        if self.distractor and self.distractor_split is None:
            raise SavibenchError(f"task {self.task!r} has no distractor sounds to mix into the pairs; pass a task "
                                 "with distractors (--task distractor) or leave --distractor out.")

    @property
    def home_count(self) -> int:
        """How many homes of the split the pairs are spread over."""
        return self.homes or SPLIT_SIZES[self.split]

    @property
    def sound_split(self) -> str:
        """The third of each category clip these homes hear."""
        return heard_split(load_task(self.task), self.split)

    @property
    def distractor_split(self) -> str | None:
        """The distractor set these homes hear (None when the task has none)."""
        return heard_distractor_split(load_task(self.task), self.split)


@dataclass(frozen=True)
class ShardPlan:
    """One shard: ``count`` pairs drawn in home ``home`` of the split, the ``chunk``-th shard of that home."""

    index: int
    home: int
    chunk: int
    count: int


def shard_plans(spec: AudioPairsSpec) -> list[ShardPlan]:
    """The shards of a dataset, in order: the pairs spread evenly over the homes, each home's cut into
    shards of at most :data:`SHARD_PAIRS`."""
    plans = []
    for home, count in enumerate(split_counts(spec.pairs, spec.home_count)):
        for chunk, first in enumerate(range(0, count, SHARD_PAIRS)):
            plans.append(ShardPlan(len(plans), home, chunk, min(SHARD_PAIRS, count - first)))
    return plans


def dataset_key(spec: AudioPairsSpec, bank: SoundBank) -> dict:
    """Everything a dataset's arrays depend on."""
    key = {"dataset_version": DATASET_VERSION, "generator_version": GENERATOR_VERSION,
           "acoustics_version": ACOUSTICS_VERSION, "sound_bank": bank.content_hash, "preset": spec.preset,
           "split": spec.split, "sound_split": spec.sound_split, "seed": spec.seed, "pairs": spec.pairs,
           "homes": spec.home_count, "shard_pairs": SHARD_PAIRS}
    if spec.distractor:  # only then, so that the plain datasets keep their keys
        key["distractor_split"] = spec.distractor_split
    return key


def dataset_dir(spec: AudioPairsSpec, bank: SoundBank | None = None) -> Path:
    """Where the dataset of ``spec`` lives in the cache (a folder named by the hash of its key)."""
    key = json.dumps(dataset_key(spec, bank or load_sound_bank()), sort_keys=True)
    return cache_dir() / "datasets" / "audio" / hashlib.sha256(key.encode()).hexdigest()[:16]


def _shard_path(folder: Path, plan: ShardPlan) -> Path:
    return folder / f"shard-{plan.index:05d}.npz"


class _PairRenderer:
    """Spectrograms of (object, node, heading, window) in one scene, through the env's audio path."""

    def __init__(self, bank: SoundBank, sound_split: str):
        self.bank, self.sound_split = bank, sound_split
        self.scene: Scene | None = None
        self.acoustics: SceneAcoustics | None = None
        # RIRs are rarely drawn twice, so none are cached; clip segments are (a clip third has 20-33 windows).
        self.audio = AudioRenderer(rir_for=self._rir, rir_cache_size=0, rirs_for=self._rirs)

    def use_scene(self, scene: Scene) -> None:
        """Render in ``scene`` from now on (its acoustics loaded from, or built into, the cache)."""
        if self.scene is None or self.scene.scene_id != scene.scene_id:
            self.scene, self.acoustics = scene, SceneAcoustics.load(scene)

    def _rir(self, key) -> np.ndarray:
        return self._rirs([key])[0]

    def _rirs(self, keys) -> list[np.ndarray]:
        return self.acoustics.rirs([(source, node, heading) for _, source, node, heading in keys])

    def clip_id(self, category: str) -> str:
        """The registered clip of ``category``'s heard third (the env's clip id)."""
        return target_clip(self.audio, self.bank, category, self.sound_split)

    def distractor_clip_id(self, name: str) -> str:
        """The registered clip of distractor sound ``name`` (the env's clip id)."""
        return distractor_clip(self.audio, self.bank, name)

    def render(self, sources: list[list[SoundSource]]) -> np.ndarray:
        """float16 spectrograms (n, 65, 26, 2), each of its pair's sources heard together, :data:`RENDER_BATCH`
        pairs at a time."""
        parts = [self.audio.render(sources[first:first + RENDER_BATCH])
                 for first in range(0, len(sources), RENDER_BATCH)]
        return np.concatenate(parts).astype(np.float16)


def draw_shard(spec: AudioPairsSpec, plan: ShardPlan, renderer: _PairRenderer) -> dict[str, np.ndarray]:
    """The arrays of one shard, drawn from a generator seeded by (seed, home, chunk) only."""
    scene = load_scene(spec.split, plan.home, spec.preset)
    renderer.use_scene(scene)
    rng = np.random.default_rng([spec.seed, scene_seed(spec.split, plan.home), plan.chunk])
    by_category: dict[str, list] = {}
    for obj in scene.objects:
        by_category.setdefault(obj.category, []).append(obj)
    categories = sorted(by_category)
    picked = rng.integers(len(categories), size=plan.count)
    instance = rng.random(plan.count)
    objects = [by_category[categories[c]][int(u * len(by_category[categories[c]]))]
               for c, u in zip(picked, instance, strict=True)]
    nodes = rng.integers(scene.num_nodes, size=plan.count)
    headings = rng.integers(4, size=plan.count)
    phase = rng.random(plan.count)
    sources, windows = [], []
    for obj, node, heading, u in zip(objects, nodes, headings, phase, strict=True):
        clip_id = renderer.clip_id(obj.category)
        window = int(u * renderer.audio.n_windows(clip_id))
        windows.append(window)
        sources.append([SoundSource(clip_id, window, (scene.scene_id, tuple(obj.position), int(node), int(heading)))])
    extra = _add_distractors(spec, scene, rng, renderer, objects, nodes, headings, sources) if spec.distractor else {}
    delta = np.array([obj.position for obj in objects], dtype=np.float64) - scene.node_positions[nodes]
    forward, rightward = _heading_frame(delta, headings)
    geodesic = [scene.distances[node, list(obj.view_points)].min() for obj, node in zip(objects, nodes, strict=True)]
    return {
        "spectrogram": renderer.render(sources),
        "category": np.array([obj.category_index for obj in objects], dtype=np.int16),
        "goal_offset": np.stack([forward, rightward], axis=1).astype(np.float32),
        "euclidean_distance": np.hypot(delta[:, 0], delta[:, 1]).astype(np.float32),
        "geodesic_distance": np.array(geodesic, dtype=np.float32),
        "scene_id": np.array([scene.scene_id] * plan.count),
        "node": nodes.astype(np.int32), "heading": headings.astype(np.int8),
        "object_id": np.array([obj.id for obj in objects], dtype=np.int32),
        "window": np.array(windows, dtype=np.int32),
        **extra,
    }


def _add_distractors(spec: AudioPairsSpec, scene: Scene, rng: np.random.Generator, renderer: _PairRenderer,
                     objects: list, nodes: np.ndarray, headings: np.ndarray,
                     sources: list[list[SoundSource]]) -> dict[str, np.ndarray]:
    """Append one distractor source to every pair's sources (drawn after the target's draws); their arrays."""
    names = renderer.bank.distractor_names(spec.distractor_split)
    picked = rng.integers(len(names), size=len(objects))
    place = rng.random(len(objects))
    placed = []
    for pair, (obj, node, heading) in enumerate(zip(objects, nodes, headings, strict=True)):
        far = np.nonzero(scene.distances[:, list(obj.view_points)].min(axis=1) >= MIN_DISTRACTOR_DISTANCE)[0]
        if len(far) == 0:
            raise SavibenchError(f"home {scene.scene_id} has no node {MIN_DISTRACTOR_DISTANCE} m from object "
                                 f"{obj.id}'s view points for a distractor; use a larger preset.")
        where = int(far[int(place[pair] * len(far))])
        clip_id = renderer.distractor_clip_id(names[picked[pair]])
        x, y, _ = scene.node_positions[where]
        window = sources[pair][0].window_index % renderer.audio.n_windows(clip_id)  # as the env ties the two
        sources[pair].append(SoundSource(clip_id, window, (scene.scene_id, (float(x), float(y), DISTRACTOR_HEIGHT),
                                                           int(node), int(heading))))
        placed.append(where)
    return {"distractor_node": np.array(placed, dtype=np.int32), "distractor_index": picked.astype(np.int16)}


def build_audio_pairs(spec: AudioPairsSpec, on_shard: ShardProgress | None = None) -> Path:
    """Build (or finish building) the dataset of ``spec`` in the cache; its folder.

    Shards already written are kept; ``on_shard(done, total, pairs, skipped)`` is called after each.
    The manifest is written last, so a folder without one is an unfinished build.
    """
    bank = load_sound_bank()
    folder = dataset_dir(spec, bank)
    plans = shard_plans(spec)
    renderer = _PairRenderer(bank, spec.sound_split)
    for done, plan in enumerate(plans, start=1):
        path = _shard_path(folder, plan)
        skipped = load_entry(path) is not None
        if not skipped:
            save_entry(path, draw_shard(spec, plan, renderer), {"shard": asdict(plan)})
        if on_shard:
            on_shard(done, len(plans), plan.count, skipped)
    manifest = {"format": "savibench-audio-pairs", "key": dataset_key(spec, bank), "spec": asdict(spec),
                "shards": len(plans), "label_keys": list(LABEL_KEYS)}
    atomic_write_bytes(folder / MANIFEST, json.dumps(manifest, indent=1).encode())
    return folder


@dataclass
class AudioPairs:
    """A loaded dataset: per pair, the spectrogram (float16), the labels and the pose, as tensors."""

    spectrogram: torch.Tensor  # (n, 65, 26, 2) float16
    category: torch.Tensor  # (n,) int64
    goal_offset: torch.Tensor  # (n, 2) float32, forward and rightward metres
    euclidean_distance: torch.Tensor  # (n,) float32, metres
    geodesic_distance: torch.Tensor  # (n,) float32, metres
    scene_id: list[str]
    spec: AudioPairsSpec

    def __len__(self) -> int:
        return len(self.category)

    def batch(self, indices: torch.Tensor) -> dict[str, torch.Tensor]:
        """The pairs at ``indices``: ``spectrogram`` as float32 and the labels."""
        return {"spectrogram": self.spectrogram[indices].float(), "category": self.category[indices],
                "goal_offset": self.goal_offset[indices], "euclidean_distance": self.euclidean_distance[indices],
                "geodesic_distance": self.geodesic_distance[indices]}


def _shards(spec: AudioPairsSpec, folder: Path) -> Iterator[dict[str, np.ndarray]]:
    for plan in shard_plans(spec):
        entry = load_entry(_shard_path(folder, plan))
        if entry is None:
            raise SavibenchError(f"dataset shard {_shard_path(folder, plan)} is missing or corrupt; run `savibench "
                                 f"data audio --split {spec.split} --pairs {spec.pairs}` again to rebuild it.")
        yield entry[0]


def load_audio_pairs(spec: AudioPairsSpec, build: bool = False) -> AudioPairs:
    """The dataset of ``spec`` from the cache, built first when ``build`` (else a one-line error if missing)."""
    folder = build_audio_pairs(spec) if build else dataset_dir(spec)
    if not (folder / MANIFEST).is_file():
        with_distractor = f" --task {spec.task} --distractor" if spec.distractor else ""
        raise SavibenchError(f"no finished {spec.split} audio dataset of {spec.pairs} pairs (seed {spec.seed}, preset "
                             f"{spec.preset}) in {folder}; build it with `savibench data audio --split {spec.split} "
                             f"--pairs {spec.pairs} --seed {spec.seed}{with_distractor}`.")
    shards = list(_shards(spec, folder))

    def joined(key: str) -> np.ndarray:
        return np.concatenate([shard[key] for shard in shards])

    return AudioPairs(spectrogram=torch.from_numpy(joined("spectrogram")),
                      category=torch.from_numpy(joined("category").astype(np.int64)),
                      goal_offset=torch.from_numpy(joined("goal_offset")),
                      euclidean_distance=torch.from_numpy(joined("euclidean_distance")),
                      geodesic_distance=torch.from_numpy(joined("geodesic_distance")),
                      scene_id=joined("scene_id").tolist(), spec=spec)
