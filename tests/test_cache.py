"""The cache's atomic writer: whole files or none, with the mode the umask gives."""

from __future__ import annotations

import os
import stat

import pytest

from savibench.results import save_results
from savibench.sim.cache import atomic_write_bytes, load_entry, save_entry


@pytest.fixture
def umask():
    """Set the process umask for one test and restore it after."""
    old = os.umask(0o022)
    yield lambda mask: os.umask(mask)
    os.umask(old)


# Before the fix every file came out 0600 (tempfile.mkstemp's mode), which fails all three cases.
@pytest.mark.parametrize(("mask", "mode"), [(0o022, 0o644), (0o002, 0o664), (0o077, 0o600)])
def test_written_files_get_the_mode_the_umask_gives(tmp_path, umask, mask, mode):
    import numpy as np

    umask(mask)
    atomic_write_bytes(tmp_path / "plain.bin", b"x")
    save_results(tmp_path / "results.json", {"k": 1})
    save_entry(tmp_path / "entry.npz", {"a": np.arange(3)}, {"m": 1})
    for name in ("plain.bin", "results.json", "entry.npz"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode, name
    assert load_entry(tmp_path / "entry.npz")[1] == {"m": 1}
    assert not [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
