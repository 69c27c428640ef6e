"""The backends' root error, in a leaf module: a backend module can raise it without
importing :mod:`pipeline.backends`, which imports the backend modules (their factories),
so the two never import each other. :mod:`pipeline.backends` re-exports it."""

from __future__ import annotations

from scenes.errors import FreeGraspError


class BackendError(FreeGraspError):
    """An unknown backend name, or a backend that cannot start (missing package, key...)."""
