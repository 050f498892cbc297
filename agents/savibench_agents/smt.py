"""SMT+Audio (Fang et al. 2019, as adapted in the SAVi paper): a scene-memory transformer over the last steps'
audio-visual embeddings with their poses; the decoder's query is the current step's own fused embedding.

The network is :class:`savibench.train.scene_memory.SceneMemoryPolicy` (shared with SAVi, which changes only the
query): each step's element [RGB ResNet | depth ResNet | previous-action embedding | audio CNN] with its pose,
the memory of the current episode's last s_M elements, poses re-expressed relative to the current one, one
encoder and one decoder layer, actor and critic heads. Sizes per ``--preset`` are in that module.

Two stages, as the official recipe (SoundSpaces' ``savi_pretraining.yaml`` -> ``savi.yaml``):

    savibench train --agent smt --memory-size 1 --out runs/smt-1 --steps S1
    savibench train --agent smt --out runs/smt-2 --steps S2 --init-from runs/smt-1/best.pt \\
        --freeze encoder.rgb --freeze encoder.depth --freeze encoder.audio --freeze encoder.action \\
        --reinit pose_encoder --reinit fusion --reinit transformer

Stage 1 trains everything with a memory of 1 step; stage 2 remembers 150, freezes the encoders and the action
embedding, re-initialises the pose encoding, the fusion and the transformer, and keeps the heads. The budget
of the stage-2 checkpoint counts both stages. ``savibench train --agent smt --out OUT`` runs both: stage 1 on the
first half of ``--steps`` into ``OUT/stage-1``, stage 2 from its best checkpoint into ``OUT``
(:mod:`savibench.train.stages`). On the distractor task the target's one-hot category (the ``category``
observation) is appended to every memory element, as the paper does for every agent.

``savibench eval --agent smt`` without ``--checkpoint`` loads the shipped ``weights/smt-unheard-cpu.pt`` (float16):
2,002,944 env steps over both stages on the cpu preset, homes g4, acoustics a2, seed 0, the repository's
``leaderboards/runs/smt-unheard-cpu-g4a2-s0``.
"""

from __future__ import annotations

from savibench.train.agent import LearnedAgent, shipped_weights
from savibench.train.scene_memory import STAGE_MEMORY, SceneMemoryPolicy, memory_sizes


class SMTAgent(LearnedAgent):
    """SMT+Audio: scene-memory transformer, the current embedding as the query."""

    name = "smt"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("rgb", "depth", "spectrogram", "pose")
    privileged_keys: tuple[str, ...] = ()
    optional_observation_keys: tuple[str, ...] = ("category",)
    default_checkpoint = shipped_weights("savibench_agents", "smt-unheard-cpu.pt")
    stage_two_freeze = ("encoder.rgb", "encoder.depth", "encoder.audio", "encoder.action")
    stage_two_reinit = ("pose_encoder", "fusion", "transformer")

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None,
                     memory_size: int = STAGE_MEMORY[2]) -> SceneMemoryPolicy:
        """A fresh scene-memory policy with ``preset``'s widths remembering ``memory_size`` steps (the target's
        category appended to its elements if ``category`` is among the keys)."""
        with_category = "category" in (observation_keys or ())
        return SceneMemoryPolicy(memory_sizes(preset), memory_size, with_category=with_category)
