"""Writing files atomically, with the permissions the user's umask asks for.

Every file FreeGrasp writes goes through :func:`atomic_write_bytes`: the data lands in a
temporary file in the destination folder, which is renamed over the destination, so a
reader (or a crash) never sees half a file. ``tempfile.mkstemp`` creates its file with
mode 0600; the finished file gets ``0666 & ~umask`` instead, as ``open()`` would give it.
"""

from __future__ import annotations

import json
import os
import tempfile
import threading
from pathlib import Path
from typing import Any

_UMASK: list[int] = []
_UMASK_LOCK = threading.Lock()


def process_umask() -> int:
    """The process's umask (read once; from ``/proc`` where it can, so the umask is never
    changed, even for an instant, while other threads create files)."""
    with _UMASK_LOCK:
        if not _UMASK:
            _UMASK.append(_read_umask())
        return _UMASK[0]


def _read_umask() -> int:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write_bytes(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename;
    the file's mode is ``0666 & ~umask``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~process_umask())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path | str, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path | str, obj: Any) -> None:
    atomic_write_bytes(path, json.dumps(obj, indent=2).encode())


def read_json_object(path: Path | str, remedy: str,
                     error: type[Exception] = ValueError) -> dict[str, Any]:
    """The JSON object stored in ``path``. A file that cannot be read, is not JSON or holds
    something else than an object raises ``error`` naming the file and ``remedy`` (what
    the user should do)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise error(f"{path}: not readable JSON ({err}); {remedy}") from None
    if not isinstance(data, dict):
        raise error(f"{path}: expected a JSON object, found {type(data).__name__}; {remedy}")
    return data
