"""savibench: semantic audio-visual navigation, pip-installable.

The layers, lowest first: :mod:`savibench.sim` (scenes, navigation grid, rendering, acoustics,
sounds), :mod:`savibench.envs` (gymnasium / PettingZoo environments), :mod:`savibench.metrics`,
the evaluation loop and the leaderboards. Data flows one way, from scene to leaderboard.
"""

__version__ = "0.1.0"
