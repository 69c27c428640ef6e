"""Where the console's scene comes from: a generated scene, a simulated scene of one of
our dataset builds, or a real FreeGraspData row (an image and its ground truth, no
simulation); the dataset folder it was opened from; the current observation.

:class:`Sources` makes and keeps the world; the controller tells the views.
"""

from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np

from console.access import DataRoots
from console.state import ConsoleError, ImageScenario, SceneSource
from console.worlds import WorldFactory
from scenes.views import Observation


class Sources:
    """The world and where it came from.

    ``world`` (a :class:`robots.world.SimWorld` or a stand-in), ``source``, ``obs`` (the
    last observation), ``image_only`` (a real row's image), ``dataset`` (an open
    :class:`scenes.freegraspdata.FreeGraspDataset`), ``target`` (the scenario's target
    instance: truth, for judging) and ``hint`` (its instruction).
    """

    def __init__(self, worlds: WorldFactory, world_kw: dict[str, Any], data_roots: DataRoots,
                 lock: threading.RLock) -> None:
        self.worlds = worlds
        self.world_kw = world_kw
        self.data_roots = data_roots
        self._lock = lock
        self.world: Any = None
        self.source: SceneSource | None = None
        self.obs: Observation | None = None
        self.image_only: ImageScenario | None = None
        self.dataset: Any = None
        self.target: int | None = None
        self.hint: str | None = None
        self.objects_out: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ worlds

    def generated(self, seed: int, n_objects: int | None) -> tuple[Any, SceneSource]:
        world = self.worlds.generated(seed, n_objects, **self.world_kw)
        return world, SceneSource("generated", seed=seed, n_objects=n_objects)

    def adopt(self, world: Any, source: SceneSource | None, target: int | None,
              hint: str | None) -> Any:
        """Make ``world`` current; returns the previous world (to close) or None."""
        with self._lock:
            old = self.world
            self.world, self.source, self.target = world, source, target
            self.hint, self.image_only = hint, None
        return old if old is not None and old is not world else None

    def observe(self) -> None:
        w = self.require_world()
        obs = w.observe()
        out = self.outside_red_bin()
        with self._lock:
            self.obs, self.objects_out = obs, out

    def outside_red_bin(self) -> dict[int, np.ndarray]:
        """``T_world_obj`` of every object not in the red bin (held, or in the blue bin)."""
        w = self.world
        if w is None:
            return {}
        return {i: w.object_pose(i) for i in w.object_ids() if not w.in_red_bin(i)}

    def require_world(self) -> Any:
        if self.world is None:
            if self.image_only is not None:
                raise ConsoleError("this scenario is a real image without a simulated scene: "
                                   "the robot cannot execute it (load one of our builds or a "
                                   "generated scene)")
            raise ConsoleError("no scene loaded yet")
        if self.image_only is not None:
            raise ConsoleError("a real FreeGraspData image is shown: load a simulated scene "
                               "(New scene, or a row of one of our builds) to run steps")
        return self.world

    # ------------------------------------------------------------------ datasets

    def resolve_dataset(self, root: Path | str) -> Path:
        """``root`` if the console may open it (under its data roots), else AccessError."""
        return self.data_roots.resolve(root)

    def open_dataset(self, root: Path) -> Any:
        from scenes.freegraspdata import FreeGraspDataset

        ds = FreeGraspDataset(Path(root).expanduser())
        with self._lock:
            self.dataset = ds
        return ds

    def scenario(self, row: int) -> Any:
        if self.dataset is None:
            raise ConsoleError("open a dataset first (Dataset folder, then Open)")
        return self.dataset[int(row)]

    def scene_folder(self, row: int) -> Path | None:
        """The simulated scene folder of a row (ours), or None (a real FreeGraspData row)."""
        s = self.scenario(row)
        folder = Path(self.dataset.root) / "scenes" / f"scene{s.scene_id}"
        return folder if (folder / "scene.json").exists() else None

    def dataset_world(self, row: int) -> tuple[Any, SceneSource, Any]:
        """(world, source, scenario) of a simulated row."""
        s = self.scenario(row)
        folder = self.scene_folder(row)
        assert folder is not None
        world = self.worlds.from_folder(folder, **self.world_kw)
        return world, SceneSource("dataset", dataset=self.dataset.root, row=row, scenario=s), s

    def show_image(self, row: int) -> Any:
        """Show a real row (no simulation): its image, instance map and graph."""
        from scenes.show_dataset import graph_from_npz_occlusion

        s = self.scenario(row)
        masks = self.dataset.masks(s.scene_id)
        ids = sorted(set(np.unique(masks.instances).tolist()) - {0})
        graph = graph_from_npz_occlusion(masks.occlusion, ids) if masks.occlusion is not None \
            else None
        with self._lock:
            self.source = SceneSource("image", dataset=self.dataset.root, row=row, scenario=s)
            self.image_only = ImageScenario(s.image(), masks.instances, graph)
            self.target, self.hint = s.target_instance, s.annotation
        return s
