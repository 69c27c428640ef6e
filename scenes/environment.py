"""The package versions a result depends on, recorded with it (``dataset.json``, an
evaluation's ``run.json``): the same seed gives the same scenes only with the same physics,
rendering and numerics. ``constraints.txt`` at the top of the repository pins them all;
``make install`` installs with it. The CPU is recorded too (:func:`machine_description`):
two machines with the same pins have settled the same seed's scenes differently."""

from __future__ import annotations

import os
import platform
from importlib import metadata
from pathlib import Path

PHYSICS = ("numpy", "scipy", "pybullet", "trimesh")
"""What decides where a generated scene's objects come to rest."""
TRACKED = (*PHYSICS, "open3d", "opencv-python-headless", "torch", "networkx", "pin", "ompl",
           "viser")


def package_versions(names: tuple[str, ...] = TRACKED) -> dict[str, str]:
    """``{package: version}`` of ``names`` as installed (``"not installed"`` if absent),
    and ``python``."""
    out = {"python": platform.python_version()}
    for name in names:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def physics_differences(recorded: dict[str, str] | None) -> list[str]:
    """``"pybullet 3.2.6 then, 3.2.7 now"`` for each physics package whose version differs
    from ``recorded`` (nothing when nothing was recorded)."""
    if not recorded:
        return []
    now = package_versions(PHYSICS)
    return [f"{k} {recorded[k]} then, {now[k]} now" for k in PHYSICS
            if k in recorded and recorded[k] != now[k]]


def cpu_model(cpuinfo: Path = Path("/proc/cpuinfo")) -> str:
    """The CPU's model name (``/proc/cpuinfo``'s first ``model name``, else what
    :func:`platform.processor` says, else ``"unknown CPU"``)."""
    try:
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return value.strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_description() -> str:
    """``"AMD EPYC (x86_64), 2 CPUs, Linux"``: what a build or a run was computed on."""
    return f"{cpu_model()} ({platform.machine()}), {os.cpu_count()} CPUs, {platform.system()}"
