"""On-disk cache for built scenes, acoustic precomputations and the sound bank.

Entries are written atomically (temporary file + ``os.replace``) and carry a SHA-256 checksum of
their payload, so an interrupted write never leaves a half entry and a corrupt or truncated one is
detected, reported in one line and rebuilt. Every file savibench writes goes through
:func:`atomic_write_bytes` and gets the mode ``open()`` would give it (0666 less the umask), so a
shared cache or leaderboard folder stays readable to others.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np
import platformdirs

from savibench.errors import SavibenchError

_MAGIC = b"SAVIBENCH-CACHE-1\n"


def cache_dir() -> Path:
    """The cache root: ``$SAVIBENCH_CACHE`` if set, else the user cache dir; created if missing."""
    root = Path(os.environ.get("SAVIBENCH_CACHE") or platformdirs.user_cache_dir("savibench"))
    try:
        root.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=root, prefix=".probe-", delete=True)
        probe.close()
    except OSError as exc:
        raise SavibenchError(
            f"cache directory {str(root)!r} is not writable ({exc.strerror or exc}); "
            "set SAVIBENCH_CACHE to a writable directory."
        ) from None
    return root


def _umask() -> int:
    """The process's umask (reading it means setting it, so it is set straight back)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one.

    The file gets the mode a plain ``open(path, "wb")`` would create (0666 less the umask), not
    the 0600 of the temporary file it is written through.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.chmod(tmp, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def save_entry(path: Path, arrays: dict[str, np.ndarray], meta: dict) -> None:
    """Store named arrays plus JSON metadata as one checksummed cache entry."""
    buf = io.BytesIO()
    np.savez_compressed(buf, __meta__=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays)
    payload = buf.getvalue()
    digest = hashlib.sha256(payload).hexdigest().encode()
    atomic_write_bytes(path, _MAGIC + digest + b"\n" + payload)


def load_entry(path: Path) -> tuple[dict[str, np.ndarray], dict] | None:
    """Load an entry written by :func:`save_entry`.

    Returns ``None`` when the entry is missing, and also (after a one-line warning) when it is
    corrupt or truncated, so the caller rebuilds it.
    """
    path = Path(path)
    if not path.exists():
        return None
    raw = path.read_bytes()
    header_len = len(_MAGIC) + 65
    ok = raw.startswith(_MAGIC) and len(raw) > header_len
    if ok:
        digest, payload = raw[len(_MAGIC) : header_len - 1], raw[header_len:]
        ok = hashlib.sha256(payload).hexdigest().encode() == digest
    if not ok:
        warnings.warn(f"cache entry {path} is corrupt or truncated; rebuilding it", stacklevel=2)
        return None
    with np.load(io.BytesIO(payload)) as npz:
        arrays = {k: npz[k] for k in npz.files if k != "__meta__"}
        meta = json.loads(npz["__meta__"].tobytes().decode())
    return arrays, meta
