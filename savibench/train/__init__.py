"""PPO and DD-PPO training shared by every learning agent.

The blocks a learning agent composes (:mod:`encoders`, :mod:`policy`), the machinery that trains it
(:mod:`rollout`, :mod:`ppo`, :mod:`distributed`, :mod:`trainer`), the checkpoint format
(:mod:`checkpoint`), the inference side every learned agent plugin shares (:mod:`agent`) and the
learning-curve figure (:mod:`curves`). Agents themselves live in the plugin distribution, one module each.
"""

# The files of a run directory (RUN_DIR), written by rank 0 of ``savibench train``.
RUN_FILE = "run.json"  # the resolved configuration, checked on --resume
METRICS_FILE = "metrics.jsonl"  # one JSON record per update and per validation
CHECKPOINT_NAME = "checkpoint.pt"  # the latest checkpoint
BEST_NAME = "best.pt"  # the checkpoint with the best validation SPL
