"""SAVi (Chen, Al-Halah, Grauman, CVPR 2021): the scene-memory transformer of SMT+Audio whose decoder query is the
goal descriptor D_t = [C_t | L_t]: the sound's category and the goal's location, inferred from sound and carried
through silence by f_λ.

The network is :class:`savibench.train.descriptor_policy.GoalDescriptorPolicy`: SMT+Audio's memory, pose encoding,
fusion, transformer and heads (:mod:`savibench.train.scene_memory`), and the goal descriptor f_D with f_λ
(:class:`~savibench.train.descriptor_policy.GoalDescriptor`). The category predictor is pretrained offline and
frozen: by default the shipped ``weights/savi-category-cpu.pt`` (float16), the best epoch of the repository's
``leaderboards/runs/descriptor-category-g4a2-cpu-s0`` (``savibench data train --module category`` on 20k pairs of
homes g4 with acoustics a2, 87.6 % val accuracy); ``--category-checkpoint`` takes another (refused in one line if it
is not a category predictor of the run's preset). The location predictor trains on each update's rollout (5 epochs
of MSE on the sounding steps, Adam 1e-3, no RL gradient), from the training-only label ``goal_vector``.

Two stages, as SMT+Audio (:mod:`savibench_agents.smt`): ``savibench train --agent savi`` runs both, stage 1
(memory 1, everything but the category predictor trains) on the first half of ``--steps`` into ``OUT/stage-1``,
then stage 2 (memory 150, encoders frozen, memory and transformer re-initialised, heads and descriptor kept) from
stage 1's best checkpoint into ``OUT``; the final budget counts both. ``--memory-size``/``--init-from`` run one
stage by hand.

On the distractor task the target's one-hot category (the ``category`` observation) replaces C_t, is an input of
the location predictor and is appended to the memory elements. ``--ablation NAME`` trains one of the paper's
ablations (:data:`savibench.train.descriptor_policy.ABLATIONS`), recorded in run.json, the checkpoint and the
results' budget.

Our choice, for the ablations' cost: the reproduction plan trains each ablation's stage 2 from the full model's
stage 1 (``--stage-one-from``, :mod:`savibench.train.stages`) rather than a stage 1 of its own. The paper and the
official code are silent on whether the ablations were pretrained apart; an ablation changes what the decoder is
queried with, the transformer that reads the query is re-initialised in stage 2 anyway, and with a shared stage 1
the ablations differ from the full model only where they are meant to (the same encoders and heads to start
from), at half the training cost. The budget still counts both stages. The GRU ablation has no memory and trains
in one stage. The off-policy ablation re-initialises the descriptor (its offline location predictor and the
pretrained category predictor, both loaded at construction) instead of taking stage 1's on-policy one.

    savibench train --agent savi --task unheard --out runs/savi
    savibench eval --agent savi --checkpoint runs/savi/best.pt --task unheard
"""

from __future__ import annotations

from savibench.train.agent import LearnedAgent, shipped_weights
from savibench.train.descriptor_policy import (
    ABLATIONS,
    LOCATION_LABEL,
    GoalDescriptor,
    GoalDescriptorPolicy,
    GoalDescriptorRecurrentPolicy,
    check_ablation,
)
from savibench.train.encoders import network_sizes
from savibench.train.policy import ActorCritic
from savibench.train.scene_memory import STAGE_MEMORY, memory_sizes

from .chen import AudioVisualEncoder
from .smt import SMTAgent

CATEGORY_WEIGHTS = shipped_weights("savibench_agents", "savi-category-cpu.pt")
OFFLINE_LOCATION_WEIGHTS = shipped_weights("savibench_agents", "gan-location-cpu.pt")


class SaviAgent(LearnedAgent):
    """SAVi: scene-memory transformer queried by the goal descriptor (or one of its ablations)."""

    name = "savi"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("rgb", "depth", "spectrogram", "pose")
    optional_observation_keys: tuple[str, ...] = ("category",)
    privileged_keys: tuple[str, ...] = ()
    label_keys: tuple[str, ...] = (LOCATION_LABEL,)
    default_checkpoint = shipped_weights("savibench_agents", "savi-unheard-cpu.pt")
    stage_two_freeze = SMTAgent.stage_two_freeze
    stage_two_reinit = SMTAgent.stage_two_reinit
    shared_stage_one_reinit = {"off-policy": ("descriptor",)}  # built from offline weights, not stage 1's
    ablations = ABLATIONS

    @classmethod
    def build_policy(cls, preset: str, observation_keys: tuple[str, ...] | None = None,
                     memory_size: int = STAGE_MEMORY[2], ablation: str | None = None,
                     category_checkpoint: str | None = None) -> ActorCritic:
        """A fresh SAVi policy with ``preset``'s widths: the pretrained category predictor loaded and frozen, the
        location predictor fresh; reading ``category`` if it is among the keys (distractor)."""
        descriptor = GoalDescriptor(preset, category_checkpoint or CATEGORY_WEIGHTS,
                                    category_input="category" in (observation_keys or ()), ablation=ablation,
                                    location_checkpoint=OFFLINE_LOCATION_WEIGHTS)
        if ablation == "gru":
            sizes = network_sizes(preset)
            encoder = AudioVisualEncoder(sizes, descriptor.category_input)
            return GoalDescriptorRecurrentPolicy(encoder, sizes.hidden, descriptor)
        return GoalDescriptorPolicy(memory_sizes(preset), memory_size, descriptor)

    @classmethod
    def with_ablation(cls, ablation: str | None) -> type[SaviAgent]:
        """The agent class of ``ablation`` (the oracle descriptor reads privileged facts instead of a label)."""
        if check_ablation(ablation) != "oracle-descriptor":
            return cls
        return type(cls.__name__, (cls,), {"privileged_keys": (LOCATION_LABEL, "category"), "label_keys": (),
                                           "optional_observation_keys": ()})

    def __init__(self, checkpoint: str | None = None, policy: ActorCritic | None = None,
                 training_steps: int | None = None):
        super().__init__(checkpoint=checkpoint, policy=policy, training_steps=training_steps)
        ablation = self.policy.descriptor.ablation
        variant = type(self).with_ablation(ablation)
        self.privileged_keys, self.label_keys = variant.privileged_keys, variant.label_keys
        self.optional_observation_keys = variant.optional_observation_keys
        self.variant = ablation
