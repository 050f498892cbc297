"""The simulator: procedural homes, navigation grid, rendering, acoustics and sounds."""

from savibench.sim.scene import Scene, load_scene, load_scene_by_id

__all__ = ["Scene", "load_scene", "load_scene_by_id"]
