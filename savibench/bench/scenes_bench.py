"""Benchmark: seconds to build a scene (geometry, graph, views) and its cache size, on one core."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import numpy as np

from savibench.sim.cache import save_entry
from savibench.sim.scene import _to_entry, build_scene


def run_scenes_bench(preset: str = "cpu", split: str = "test", scenes: int = 3) -> dict:
    """Build ``scenes`` scenes from scratch in this process; median seconds per stage and cache MB."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for index in range(scenes):
            scene = build_scene(split, index, preset)
            path = Path(tmp) / f"{index}.npz"
            save_entry(path, *_to_entry(scene))
            rows.append({**scene.build_seconds, "total": sum(scene.build_seconds.values()),
                         "cache_mb": os.path.getsize(path) / 1e6, "nodes": scene.num_nodes})
    return {key: float(np.median([r[key] for r in rows])) for key in rows[0]} | {"scenes": scenes,
                                                                                   "preset": preset}
