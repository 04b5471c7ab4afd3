"""Atomic result files: a reader sees the previous complete file or the new one, never a part."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory, fsync, rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.fchmod(fd, 0o666 & ~umask)  # a results file, not a secret: mkstemp's 0600 is not it
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)


def dumps_result(result: dict[str, Any]) -> bytes:
    """Canonical JSON: sorted keys, floats as Python's shortest round-trip repr."""
    return (json.dumps(result, sort_keys=True, indent=2, allow_nan=False) + "\n").encode()


def write_result(path: str | os.PathLike, result: dict[str, Any]) -> None:
    atomic_write_bytes(path, dumps_result(result))
