"""Shared fixtures: an isolated cache per test session and a few small built scenes."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session", autouse=True)
def _isolated_cache(tmp_path_factory):
    if not os.environ.get("SAVIBENCH_CACHE"):
        os.environ["SAVIBENCH_CACHE"] = str(tmp_path_factory.mktemp("savibench-cache"))
    yield


@pytest.fixture(scope="session")
def cpu_test_scene():
    """The first cpu test scene, built once (views included) and cached for the session."""
    from savibench.sim import load_scene

    return load_scene("test", 0, "cpu")
