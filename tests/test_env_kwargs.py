"""Env keyword arguments: ``preset=`` overrides the task file's scene preset, unknown keywords are refused.

Before homes v2 the vector env swallowed every unknown keyword (``preset="paper"`` gave cpu homes without a
word); ``test_vector_env_refuses_unknown_keywords`` fails on that code, as does the preset test (no keyword).
"""

from __future__ import annotations

import gymnasium
import pytest

import savibench.envs  # noqa: F401  (registers the env)
from savibench.envs import ENV_ID, audionav
from savibench.errors import SavibenchError


@pytest.mark.parametrize("keyword", ["bogus", "num_env", "render"])
def test_vector_env_refuses_unknown_keywords(keyword):
    with pytest.raises(SavibenchError, match=f"no keyword '{keyword}'"):
        gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", task="unheard",
                           **{keyword: 1})


@pytest.mark.parametrize("vectorised", [False, True])
def test_preset_keyword_overrides_the_task_files(monkeypatch, vectorised):
    built = []

    class Built(Exception):
        pass

    def fake_runtime(task, split, **_):
        built.append(task)
        raise Built

    monkeypatch.setattr(audionav, "TaskRuntime", fake_runtime)
    with pytest.raises(Built):
        if vectorised:
            gymnasium.make_vec(ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", task="unheard",
                               preset="paper")
        else:
            gymnasium.make(ENV_ID, task="unheard", preset="paper")
    assert built[0].preset == "paper" and built[0].name == "unheard"


def test_unknown_preset_is_one_line_error():
    with pytest.raises(SavibenchError, match="preset"):
        gymnasium.make(ENV_ID, task="unheard", preset="gpu")
