"""Observation and action spaces of the SemanticAudioNav task (habitat's channels-last layout)."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from savibench.sim.audio import SPECTROGRAM_SHAPE
from savibench.sim.semantics import CATEGORIES

ACTION_SPACE = spaces.Discrete(4)  # 0 STOP, 1 MOVE_FORWARD, 2 TURN_LEFT, 3 TURN_RIGHT


def observation_space(keys: tuple[str, ...], image_size: int = 64, max_steps: int = 500) -> spaces.Dict:
    """The Dict space of the given observation keys."""
    all_spaces = {
        "rgb": spaces.Box(0, 255, (image_size, image_size, 3), np.uint8),
        "depth": spaces.Box(0.0, 1.0, (image_size, image_size, 1), np.float32),
        "spectrogram": spaces.Box(0.0, 20.0, SPECTROGRAM_SHAPE, np.float32),  # log1p of magnitudes
        "pose": spaces.Box(np.array([-1e3, -1e3, -np.pi, 0], np.float32),
                           np.array([1e3, 1e3, np.pi, max_steps], np.float32), dtype=np.float32),
        "category": spaces.Box(0.0, 1.0, (len(CATEGORIES),), np.float32),
    }
    return spaces.Dict({k: all_spaces[k] for k in keys})
