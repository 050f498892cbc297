"""Environments: the gymnasium env (registered as ``savibench/SemanticAudioNav-v0``), the batched
vector env (its ``vector_entry_point``) and the PettingZoo adversarial env."""

import gymnasium

ENV_ID = "savibench/SemanticAudioNav-v0"

if ENV_ID not in gymnasium.registry:
    gymnasium.register(
        id=ENV_ID,
        entry_point="savibench.envs.audionav:SemanticAudioNavEnv",
        vector_entry_point="savibench.envs.vector:BatchedAudioNavEnv",
        disable_env_checker=False,
    )
