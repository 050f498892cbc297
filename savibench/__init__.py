"""savibench: semantic audio-visual navigation, pip-installable.

The layers, lowest first: :mod:`savibench.sim` (scenes, navigation grid, rendering, acoustics,
sounds), :mod:`savibench.envs` (gymnasium / PettingZoo environments), :mod:`savibench.metrics`,
the evaluation loop and the leaderboards. Data flows one way, from scene to leaderboard.
"""

import os

__version__ = "0.1.0"

# OpenMP threads (torch's, MKL's) sleep between parallel regions instead of spinning, unless the user chose
# otherwise. Training runs the env worker beside the learner on the same cores, and a spinning thread takes the
# worker's core: on 2 cores `savibench bench train --agent chen` reads 1,252 and 1,320 env steps/s with this
# against 962 and 954 without (alternating, otherwise idle). It takes effect only if torch is imported after
# savibench (the CLI always does).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
