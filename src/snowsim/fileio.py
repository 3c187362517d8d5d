"""Writing a file whole or not at all: to a temporary name beside it, then renamed over it."""

from __future__ import annotations

import os
from pathlib import Path


def write_atomic(path: str | os.PathLike, data: bytes | memoryview, durable: bool = False) -> Path:
    """Write ``data`` to ``path`` through ``path.tmp`` and a rename, so a reader (or a crash) sees
    the old file or the new one, never a part.  durable: fsync before the rename (the data is on
    disk before the name points at it).  Whatever stops it part way (OSError, Ctrl-C, SIGTERM)
    removes the temporary file and is raised again."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(data)
            if durable:
                f.flush()
                os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
