"""PyBullet without its banner: ``pybullet`` and ``BulletClient`` imported, and clients
connected, with the C library's own stdout lines ("pybullet build time: ...",
"argv[0]=") swallowed, so a command's output and its logs hold only FreeGrasp's lines.

Import PyBullet from here (``from scenes.bullet import pybullet, BulletClient``); the
first import of ``pybullet`` anywhere prints the banner.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import sys
from collections.abc import Iterator


@contextlib.contextmanager
def quiet_c_stdout() -> Iterator[None]:
    """Send file descriptors 1 and 2 to /dev/null for the block (the banner goes to
    stderr, "argv[0]=" to stdout), C stdio buffers flushed on both sides: a pipe is fully
    buffered, and unflushed lines would come out after the block. Python exceptions still
    propagate; Python's own streams are flushed first and usable again after."""
    libc = ctypes.CDLL(None)
    for stream in (sys.stdout, sys.stderr):
        if stream is not None:
            stream.flush()
    saved = [os.dup(fd) for fd in (1, 2)]
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        libc.fflush(None)
        for fd in (1, 2):
            os.dup2(devnull, fd)
        yield
    finally:
        libc.fflush(None)
        for fd, keep in zip((1, 2), saved):
            os.dup2(keep, fd)
            os.close(keep)
        os.close(devnull)


with quiet_c_stdout():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient


def direct_client() -> BulletClient:
    """A new headless (DIRECT) PyBullet client, connected quietly."""
    with quiet_c_stdout():
        return BulletClient(connection_mode=pybullet.DIRECT)


__all__ = ["BulletClient", "direct_client", "pybullet", "quiet_c_stdout"]
