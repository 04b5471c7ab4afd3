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


def unwritable(path: str | os.PathLike, directory: bool = False) -> str | None:
    """Why ``path`` (a file, or with ``directory`` a folder to fill) could not be written, or
    None: checked before a run, so a bad ``--out`` fails at once instead of after the work."""
    path = Path(path)
    if path.exists():
        if directory:
            if not path.is_dir():
                return f"{path} exists and is not a directory"
            return None if os.access(path, os.W_OK | os.X_OK) else f"{path} is not writable"
        if path.is_dir():
            return f"{path} is a directory"
    parent = path.parent if not (directory and path.exists()) else path
    while not parent.exists():
        if parent.parent == parent:
            break
        parent = parent.parent
    if not parent.is_dir():
        return f"{parent} is not a directory"
    if not os.access(parent, os.W_OK | os.X_OK):
        return f"cannot create files in {parent}"
    # access() says yes to root everywhere; a file made and removed says what the kernel allows
    # (/proc, a read-only mount)
    try:
        fd, probe = tempfile.mkstemp(dir=parent, prefix=".swarm-twin-probe-")
    except OSError as e:
        return f"cannot create files in {parent} ({e.strerror or e})"
    os.close(fd)
    os.unlink(probe)
    return None


def save_result(path: str | os.PathLike, result: dict[str, Any]) -> Path:
    """Write ``result`` to ``path``; if that fails after all (the disk filled, a directory
    vanished), to a fallback file in the temporary directory, so the run's work is not lost.
    Returns where it went; raises only if neither can be written."""
    try:
        write_result(path, result)
        return Path(path)
    except OSError:
        fd, fallback = tempfile.mkstemp(prefix="swarm-twin-result-", suffix=".json")
        os.close(fd)
        write_result(fallback, result)
        return Path(fallback)
