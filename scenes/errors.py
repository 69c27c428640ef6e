"""Errors of the bin world. Every message says what was wrong and what to do."""

from __future__ import annotations


class FreeGraspError(Exception):
    """Root of every error FreeGrasp raises on purpose."""


class CatalogError(FreeGraspError, KeyError):
    """An object class or colour name that the catalog does not know."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class SceneGenerationError(FreeGraspError):
    """Objects could not be settled into the bin within the allowed retries."""


class DatasetError(FreeGraspError):
    """A dataset file is missing, corrupt or inconsistent. The message names the file."""


class InvalidPose(FreeGraspError, ValueError):
    """A pose or joint vector is malformed: wrong shape, NaN/inf, or not a rigid transform."""
