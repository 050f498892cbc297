"""Gan et al. (ICRA 2020), as the SAVi paper adapts it: a goal location predictor trained offline, the
aggregation f_λ, and a geometric planner. No reinforcement learning and no visual reasoning about the goal.

Each step the location predictor f_D^L (:class:`savibench.train.descriptor.LocationPredictor`, trained by
``savibench data train --module location`` on ``savibench data audio`` pairs of the train homes) reads the
spectrogram and predicts the goal's offset in the agent's frame; while the target sounds, f_λ folds it into
the estimate kept in the episode-start frame (λ = 0.5, "with our update operation f_λ" in the paper), and
through silence the pose carries the estimate; the planner of :mod:`savibench_agents.planner` walks its own
depth map to the node the estimate snaps to and STOPs there (the rule, and its ``stop_radius`` alternative,
are in that module's docstring; the sources publish none).

*Sounding* is read from the observation, as SoundSpaces' belief update does: a step whose spectrogram is all
zeros is silent (the target has stopped; no privileged ``sound_on``). On the distractor task the target's
one-hot category (the task's ``category`` observation) is also an input of the location predictor, as the
paper does for SAVi's; a checkpoint trained without it is refused there.

Weights: ``--checkpoint`` takes a supervised checkpoint (``RUN_DIR/best.pt`` of ``savibench data train``). When none
is given the shipped float16 weights are used: ``weights/gan-location-cpu.pt`` (the best epoch of the
repository's ``leaderboards/runs/gan-unheard-cpu-g4a2-s0``, homes g4, acoustics a2), and on the distractor task
``weights/gan-location-category-cpu.pt`` (the category-reading predictor of
``leaderboards/runs/gan-distractor-cpu-g4a2-s0``, trained on pairs that also hear a distractor). The leaderboard
entries were made with the runs' float32 ``best.pt``; the float16 distractor weights give the entry's Success and
SPL (1.4 %, 0.79 %), with other actions in 5 of its 1000 episodes.

    savibench data audio --split train --pairs 20000 && savibench data audio --split val --pairs 2000
    savibench data train --module location --out runs/gan-location
    savibench eval --agent gan --checkpoint runs/gan-location/best.pt --task unheard
"""

from __future__ import annotations

import numpy as np
import torch

from savibench.errors import SavibenchError
from savibench.train.agent import shipped_weights
from savibench.train.supervised import load_supervised_checkpoint, load_trained_module

from .planner import PlannerAgent


class GanAgent(PlannerAgent):
    """Learned goal location (f_D^L) -> f_λ -> own map -> shortest path; STOP on the goal node."""

    name = "gan"
    version = "1.0"
    observation_keys: tuple[str, ...] = ("depth", "pose", "spectrogram")
    privileged_keys: tuple[str, ...] = ()
    trains = False  # its predictor trains offline: `savibench data train --module location`
    takes_checkpoint = True
    default_checkpoint = shipped_weights("savibench_agents", "gan-location-cpu.pt")
    task_checkpoints = {"distractor": shipped_weights("savibench_agents", "gan-location-category-cpu.pt")}
    weight = 0.5  # f_λ's λ

    def __init__(self, checkpoint: str | None = None, stop_radius: float | None = None):
        path = checkpoint or self.default_checkpoint
        if path is None:
            raise SavibenchError("agent 'gan' has no shipped location predictor; train one with `savibench data "
                                 "train --module location --out RUN_DIR` and pass --checkpoint RUN_DIR/best.pt.")
        payload = load_supervised_checkpoint(path)
        if payload["objective"] not in ("location", "location-with-category"):
            raise SavibenchError(f"checkpoint {str(path)!r} trains module {payload['objective']!r}; gan needs a "
                                 "location predictor (savibench data train --module location).")
        super().__init__(location_source=self._predict, stop_radius=stop_radius)
        self.predictor = load_trained_module(path).float()
        self.reads_category = bool(getattr(self.predictor, "category_input", False))
        if self.reads_category:
            self.observation_keys = (*self.observation_keys, "category")
        self.budget = {"training_steps": 0, "training_pairs": (payload["config"].get("train") or {}).get("pairs"),
                       "training_objective": payload["objective"], "training_preset": payload["preset"],
                       "training_epochs": int(payload["epoch"]), "training_seed": payload["config"].get("seed")}

    @torch.inference_mode()
    def _predict(self, env_indices: list[int], observations: dict[str, np.ndarray],
                 privileged: list[dict]) -> tuple[np.ndarray, np.ndarray]:
        spectrogram = torch.as_tensor(np.asarray(observations["spectrogram"], dtype=np.float32))
        category = torch.as_tensor(observations["category"]) if self.reads_category else None
        offsets = self.predictor(spectrogram, category).double().numpy()
        sounding = spectrogram.flatten(1).abs().amax(1).numpy() > 0
        return offsets, sounding
