"""A viser viewer of one generated bin scene: coloured point cloud, bins, object labels,
camera frustum, and a panel to draw a new scene by seed.

This is what ``freegrasp console`` serves until the operator console (issue #5) lands.
"""

from __future__ import annotations

import threading
import warnings

import numpy as np
import viser

from scenes.generate import Scene, generate_scene
from scenes.views import SceneView, observe

LOOPBACK = ("127.0.0.1", "localhost", "::1")


def check_host(host: str, allow_remote: bool) -> None:
    """Refuse to bind beyond loopback unless asked: the console will move a robot."""
    if host not in LOOPBACK and not allow_remote:
        raise SystemExit(f"refusing to listen on {host}: the console controls a robot. "
                         "Pass --allow-remote to bind beyond loopback.")
    if host not in LOOPBACK:
        warnings.warn(f"listening on {host}: anyone who can reach it can drive the robot", stacklevel=2)


class SceneViewer:
    """Owns a viser server and shows one scene at a time."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, seed: int = 0):
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self._lock = threading.Lock()
        self._labels: list[viser.LabelHandle] = []
        self.server.initial_camera.position = (1.05, 0.0, 0.95)
        self.server.initial_camera.look_at = (0.5, 0.0, 0.0)
        self.server.initial_camera.up = (0.0, 0.0, 1.0)
        self._add_static()
        gui = self.server.gui
        self.info = gui.add_markdown("")
        self.seed_in = gui.add_number("Scene seed", initial_value=seed, step=1)
        button = gui.add_button("New scene")
        button.on_click(lambda _: self.show(int(self.seed_in.value)))
        self.show(seed)

    def _add_static(self) -> None:
        from scenes.workcell import Workcell

        for k, (mesh, rgb) in enumerate(Workcell.default().static_meshes()):
            self.server.scene.add_mesh_simple(f"/workcell/{k}", np.asarray(mesh.vertices, np.float32),
                                              np.asarray(mesh.faces, np.uint32), color=rgb,
                                              opacity=0.35 if k > 0 else 1.0)

    def show(self, seed: int) -> SceneView:
        with self._lock:
            scene: Scene = generate_scene(seed)
            view = observe(scene)
            pts, uv = view.camera.depth_to_points(view.depth)
            obj = view.instances[uv[:, 1], uv[:, 0]] > 0
            colours = view.rgb[uv[:, 1], uv[:, 0]]
            self.server.scene.add_point_cloud("/cloud", pts[obj].astype(np.float32), colours[obj],
                                              point_size=0.003)
            for h in self._labels:
                h.remove()
            self._labels.clear()
            for o in scene.objects:
                p = np.asarray(scene.poses[o.instance].position)
                self._labels.append(self.server.scene.add_label(f"/labels/{o.instance}", f"{o.instance} {o.class_name}",
                                            position=tuple(p + [0, 0, 0.03])))
            k = view.camera.intrinsics
            R = view.camera.T_world_cam[:3, :3]
            self.server.scene.add_camera_frustum(
                "/camera", fov=2 * np.arctan(k.height / 2 / k.fy), aspect=k.width / k.height,
                scale=0.08, image=view.rgb[::4, ::4], wxyz=_wxyz(R),
                position=tuple(view.camera.position))
            g = view.graph
            self.info.content = (f"**Scene seed {seed}**: {len(scene.objects)} objects, "
                                 f"free: {g.free_objects()}")
            return view

    def serve_forever(self) -> None:
        self.server.sleep_forever()


def _wxyz(R: np.ndarray) -> tuple[float, float, float, float]:
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(R).as_quat()
    return (float(w), float(x), float(y), float(z))
