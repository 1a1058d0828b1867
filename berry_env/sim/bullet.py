"""PyBullet, imported and connected without its start-up lines.

PyBullet writes ``pybullet build time: ...`` to standard error when it is first imported, and
``pybullet_utils``' ``BulletClient`` connects with an empty ``options`` string, which makes it
write ``argv[0]=`` to standard output for every client.  ``pybullet`` (and ``BulletClient``) here are
imported with file descriptor 2 sent to the null device for the import only; ``connect`` opens a physics
client with no options (the same physics, nothing written).
"""

from __future__ import annotations

import contextlib
import os
import sys


@contextlib.contextmanager
def _stderr_to_devnull():
    """File descriptor 2 sent to the null device inside the block (Python's own buffer flushed first)."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError, AttributeError):  # no real descriptor 2 (an embedded interpreter)
        yield
        return
    try:
        null = os.open(os.devnull, os.O_WRONLY)
        try:
            os.dup2(null, 2)
        finally:
            os.close(null)
        yield
    finally:
        os.dup2(saved, 2)
        os.close(saved)


if "pybullet" in sys.modules:
    import pybullet
    from pybullet_utils.bullet_client import BulletClient
else:
    with _stderr_to_devnull():
        import pybullet
        from pybullet_utils.bullet_client import BulletClient


def connect(connection_mode: int) -> int:
    """A new physics client of ``connection_mode`` (``pybullet.DIRECT`` or ``pybullet.GUI``)."""
    return pybullet.connect(connection_mode)


__all__ = ["BulletClient", "connect", "pybullet"]
