"""The worlds the console drives: a factory protocol and the PyBullet one."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any, Protocol


class WorldFactory(Protocol):
    """Makes the worlds the console drives (see :class:`SimWorlds`)."""

    def generated(self, seed: int, n_objects: int | None, **kw: Any) -> Any: ...

    def from_folder(self, folder: Path, **kw: Any) -> Any: ...


class SimWorlds:
    """PyBullet worlds (:class:`robots.world.SimWorld`)."""

    def generated(self, seed: int, n_objects: int | None, **kw: Any) -> Any:
        from robots.world import SimWorld

        # generated scenes are settled by the generator's own physics (drift < 2 mm when
        # reloaded), so SimWorld's 1 s re-settle (about 4 s wall) is skipped
        return SimWorld.generated(seed, n_objects=n_objects,
                                  **{"settle": 0.0, "config": pick_config(), **kw})

    def from_folder(self, folder: Path, **kw: Any) -> Any:
        from robots.world import SimWorld

        return SimWorld.from_folder(folder, **{"config": pick_config(), **kw})


STREAM_HZ = 120.0
"""Joint states per second of *simulated* time asked from the executor: twice the display
rate, so the animation stays above 30 Hz when the simulation runs slower than real time."""


def pick_config() -> Any:
    """The executor's settings with joint states streamed at :data:`STREAM_HZ`."""
    from robots.pick import PickConfig

    return replace(PickConfig(), stream_hz=STREAM_HZ)
