"""The console's 3D scene: point cloud, workcell, marks, mask, grasps, camera, ground truth.

Pure helpers (``cloud_points``, ``mark_points``, ``gripper_outline``) compute geometry in the
world frame [m]; :class:`SceneDrawer` puts it into a viser scene under fixed node names:

``/workcell/*`` table and bins · ``/cloud`` the observation's coloured points (the chosen
object's mask recoloured) · ``/camera`` the camera frustum with its image · ``/marks/{id}``
a clickable sphere per mark with its number as a label · ``/grasps/{k}`` a gripper outline
per candidate (chosen bright, others dimmed) with a clickable knob, ``/grasps/push`` the
drag Execute makes when no grasp reaches the object · ``/graph`` occlusion
arrows between marks (a -> b: a lies on b) · ``/truth/*`` ground truth labels ·
``/sim_objects/{i}`` objects out of the red bin (held, or in the blue bin), drawn from the
simulation since the camera does not see them.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import trimesh
import viser
import viser.transforms as vtf

from pipeline.grasping.push import PushCandidate
from pipeline.records import GraspCandidate, Mark
from scenes.views import Observation

MASK_RGB = (40, 255, 80)
TARGET_RGB = (255, 0, 255)
FIRST_PICK_RGB = (0, 220, 255)
MARK_RGB = (255, 210, 0)
CHOSEN_RGB = (40, 230, 60)
GRASP_RGB = (120, 140, 210)
GRASP_SELECTED_RGB = (40, 230, 60)
REFUSED_GRASP_RGB = (150, 150, 150)  # a candidate the collision check refused
PUSH_RGB = (240, 150, 30)  # the drag into the open when no grasp reaches the object
GRASP_BEST_RGB = (255, 150, 40)
BELIEVED_RGB = (255, 140, 0)  # an estimated occlusion edge
CHAIN_RGB = (220, 20, 60)  # an edge of the chain from the pick to the target
FADED_RGB = (235, 235, 235)  # what an edge of probability 0 would fade to
AGREED_RGB = (30, 170, 60)  # with the simulator's graph shown: estimated and true
MISSED_RGB = (230, 30, 30)  # true, not estimated
SPURIOUS_RGB = (150, 150, 150)  # estimated, not true
FINGER_BACK = 0.04  # finger length behind the grasp point [m]
STEM = 0.06  # approach stem drawn behind the palm [m]


def wxyz_from_matrix(R: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (w, x, y, z) of the rotation in ``R``'s top-left 3 x 3 block.
    viser's own conversion, not scipy's: scenes are drawn while torch is still being
    imported in another thread, and scipy's array checks fail on a half-imported torch."""
    w, x, y, z = vtf.SO3.from_matrix(np.asarray(R, dtype=float)[:3, :3]).wxyz
    return (float(w), float(x), float(y), float(z))


def cloud_points(obs: Observation, stride: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """World points (M, 3) float32, colours (M, 3) uint8 and pixels (M, 2) (u, v) of every
    ``stride``-th pixel (both directions) with depth."""
    pts, uv = obs.camera.depth_to_points(obs.depth)
    keep = (uv[:, 0] % stride == 0) & (uv[:, 1] % stride == 0)
    pts, uv = pts[keep], uv[keep]
    return pts.astype(np.float32), obs.rgb[uv[:, 1], uv[:, 0]].astype(np.uint8), uv


def recolour(colours: np.ndarray, uv: np.ndarray, mask: np.ndarray,
             rgb: tuple[int, int, int], alpha: float = 0.7) -> np.ndarray:
    """Blend the colours of the points whose pixel lies in ``mask`` (H, W) towards ``rgb``."""
    sel = mask[uv[:, 1], uv[:, 0]]
    out = colours.copy()
    out[sel] = (alpha * np.asarray(rgb, float) + (1 - alpha) * colours[sel]).astype(np.uint8)
    return out


def mark_points(obs: Observation, marks: Sequence[Mark], window: int = 4) -> np.ndarray:
    """The 3D point (N, 3) under each mark: its pixel deprojected with the median depth of
    the finite depths in a (2 window + 1)^2 patch (the image's median if none)."""
    h, w = obs.depth.shape
    finite = obs.depth[np.isfinite(obs.depth)]
    fallback = float(np.median(finite)) if finite.size else 0.5
    uv, z = [], []
    for m in marks:
        u = int(np.clip(round(m.uv[0]), 0, w - 1))
        v = int(np.clip(round(m.uv[1]), 0, h - 1))
        patch = obs.depth[max(0, v - window):v + window + 1, max(0, u - window):u + window + 1]
        patch = patch[np.isfinite(patch)]
        uv.append((u, v))
        z.append(float(np.median(patch)) if patch.size else fallback)
    if not uv:
        return np.zeros((0, 3))
    return obs.camera.deproject(np.asarray(uv, float), np.asarray(z))


def faded(rgb: tuple[int, int, int], probability: float) -> tuple[int, int, int]:
    """``rgb`` blended towards :data:`FADED_RGB` as ``probability`` [0, 1] falls: an edge
    the estimator is sure of in full colour, a doubtful one pale."""
    p = min(max(float(probability), 0.0), 1.0)
    return tuple(int(round(p * c + (1 - p) * f)) for c, f in zip(rgb, FADED_RGB, strict=True))  # type: ignore[return-value]


def graph_arrows(believed: set[tuple[int, int]], chain: set[tuple[int, int]],
                 truth: set[tuple[int, int]] | None,
                 probability: Mapping[tuple[int, int], float] | None = None
                 ) -> list[tuple[int, int, tuple[int, int, int]]]:
    """Occlusion arrows (a, b, colour) between marks: the ``believed`` edges, those of the
    ``chain`` to the target highlighted, each faded by its ``probability`` where the
    estimator gave one; with the simulator's edges (``truth``), agreed, missed and
    not-there edges instead."""
    if truth is None:
        probability = probability or {}
        return [(a, b, faded(CHAIN_RGB if (a, b) in chain else BELIEVED_RGB,
                             probability.get((a, b), 1.0))) for a, b in sorted(believed)]
    return ([(a, b, AGREED_RGB) for a, b in sorted(believed & truth)]
            + [(a, b, MISSED_RGB) for a, b in sorted(truth - believed)]
            + [(a, b, SPURIOUS_RGB) for a, b in sorted(believed - truth)])


def arrow_segments(p: np.ndarray, q: np.ndarray, lift: float = 0.02,
                   head: float = 0.012) -> np.ndarray:
    """(3, 2, 3) line segments [m] of an arrow from above ``p`` to above ``q`` (both lifted
    by ``lift`` along world z): the shaft and a two-stroke head at ``q``, in the
    horizontal plane."""
    a, b = np.asarray(p, float) + [0, 0, lift], np.asarray(q, float) + [0, 0, lift]
    d = b - a
    n = float(np.linalg.norm(d[:2]))
    u = d / max(float(np.linalg.norm(d)), 1e-9)
    side = np.array([-d[1], d[0], 0.0]) / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    tip = b - u * 0.008  # stop short of the mark's sphere
    return np.array([[a, tip], [tip, tip - head * u + 0.5 * head * side],
                     [tip, tip - head * u - 0.5 * head * side]])


def push_arrow(c: PushCandidate, head: float = 0.015) -> np.ndarray:
    """Segments (3, 2, 3) world [m] of an arrow along the push ``c``: from where the pads
    press to where they stop, with a two-stroke head ``head`` long."""
    a, b = np.asarray(c.start, dtype=float), np.asarray(c.end, dtype=float)
    d = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
    side = np.cross(d, [0.0, 0.0, 1.0])
    return np.stack([[a, b], [b, b - head * d + 0.5 * head * side],
                     [b, b - head * d - 0.5 * head * side]])


def gripper_outline(g: GraspCandidate) -> tuple[np.ndarray, np.ndarray]:
    """Line segments (5, 2, 3) of a parallel-jaw outline in the world frame and the knob
    position (3,) at the end of its approach stem.

    graspnet frame: x approach (into the object), y closing; fingers span y = +-width/2 from
    x = -FINGER_BACK (palm) to x = depth (tips)."""
    w2, d = max(float(g.width), 0.005) / 2, max(float(g.depth), 0.005)
    p = np.array([
        [[-FINGER_BACK, -w2, 0], [d, -w2, 0]],  # finger
        [[-FINGER_BACK, w2, 0], [d, w2, 0]],  # finger
        [[-FINGER_BACK, -w2, 0], [-FINGER_BACK, w2, 0]],  # palm
        [[-FINGER_BACK, 0, 0], [-FINGER_BACK - STEM, 0, 0]],  # stem
        [[0, -w2, 0], [0, w2, 0]],  # closing line through the grasp point
    ])
    T = np.asarray(g.T_world_grasp, float)
    world = p.reshape(-1, 3) @ T[:3, :3].T + T[:3, 3]
    knob = np.array([-FINGER_BACK - STEM, 0, 0]) @ T[:3, :3].T + T[:3, 3]
    return world.reshape(-1, 2, 3), knob


class SceneDrawer:
    """Draws console state into ``server.scene`` (thread-safe; one lock for all updates)."""

    def __init__(self, server: viser.ViserServer, stride: int = 2, point_size: float = 0.003,
                 max_grasps: int = 20) -> None:
        self.server = server
        self.stride = stride
        self.point_size = point_size
        self.max_grasps = max_grasps
        self._lock = threading.RLock()
        self._cloud: viser.PointCloudHandle | None = None
        self._base_colours: np.ndarray | None = None
        self._uv: np.ndarray | None = None
        self._obs: Observation | None = None
        self._marks: list[Any] = []
        self._grasps: list[tuple[viser.LineSegmentsHandle, Any]] = []
        self._refused: list[viser.LineSegmentsHandle] = []  # grey: refused by the collision check
        self._truth: list[Any] = []
        self._graph: Any = None
        self._objects: dict[int, Any] = {}
        self._workcell: list[Any] = []
        self._mask: np.ndarray | None = None
        self._overlay: list[tuple[np.ndarray, tuple[int, int, int]]] = []
        self.updates = 0
        self.may_click: Callable[[Any], bool] = lambda _event: True
        """Whether the tab behind a click on a mark or grasp knob may act on it."""
        self.acting: Callable[[Any], Any] = lambda _event: contextlib.nullcontext()
        """A context naming the clicking tab while its click is handled."""

    def _clicked(self, on_click: Callable[[int], None], value: int) -> Callable[[Any], None]:
        def handle(event: Any) -> None:
            if self.may_click(event):
                with self.acting(event):
                    on_click(value)
        return handle

    # ------------------------------------------------------------------ static

    def draw_workcell(self, workcell: Any) -> None:
        with self._lock:
            for h in self._workcell:
                h.remove()
            self._workcell = []
            for k, (mesh, rgb) in enumerate(workcell.static_meshes()):
                self._workcell.append(self.server.scene.add_mesh_simple(
                    f"/workcell/{k}", np.asarray(mesh.vertices, np.float32),
                    np.asarray(mesh.faces, np.uint32), color=tuple(int(c) for c in rgb),
                    opacity=None if k == 0 else 0.55))

    # ------------------------------------------------------------------ observation

    def draw_observation(self, obs: Observation | None) -> None:
        """The cloud and camera of ``obs`` (None: remove them)."""
        with self._lock:
            self._obs = obs
            self._mask = None
            self._overlay = []
            if obs is None:
                if self._cloud is not None:
                    self._cloud.remove()
                    self._cloud = None
                self.server.scene.add_frame("/camera", show_axes=False, visible=False)
                return
            pts, colours, uv = cloud_points(obs, self.stride)
            self._base_colours, self._uv = colours, uv
            self._cloud = self.server.scene.add_point_cloud(
                "/cloud", pts, colours, point_size=self.point_size, point_shape="square")
            k = obs.camera.intrinsics
            T = obs.camera.T_world_cam
            self.server.scene.add_camera_frustum(
                "/camera", fov=float(2 * np.arctan(k.height / 2 / k.fy)),
                aspect=k.width / k.height, scale=0.06, thickness=0.002,
                image=obs.rgb[::4, ::4], format="jpeg", wxyz=wxyz_from_matrix(T),
                position=tuple(T[:3, 3]))

    def highlight(self, mask: np.ndarray | None,
                  overlay: Sequence[tuple[np.ndarray, tuple[int, int, int]]] = ()) -> None:
        """Recolour the cloud: ground-truth ``overlay`` (masks, colours), then ``mask``."""
        with self._lock:
            self._mask, self._overlay = mask, list(overlay)
            self._apply_colours()

    def _apply_colours(self) -> None:
        if self._cloud is None or self._base_colours is None or self._uv is None:
            return
        c = self._base_colours
        for m, rgb in self._overlay:
            if m.shape == self._obs.depth.shape:  # type: ignore[union-attr]
                c = recolour(c, self._uv, m, rgb, 0.75)
        if self._mask is not None and self._mask.shape == self._obs.depth.shape:  # type: ignore[union-attr]
            c = recolour(c, self._uv, self._mask, MASK_RGB, 0.7)
        self._cloud.colors = c

    # ------------------------------------------------------------------ proposal

    def draw_marks(self, obs: Observation | None, marks: Sequence[Mark], chosen: int | None,
                   on_click: Callable[[int], None] | None = None) -> None:
        with self._lock:
            for h in self._marks:
                h.remove()
            self._marks = []
            if obs is None or not marks:
                return
            for m, p in zip(marks, mark_points(obs, marks)):
                is_chosen = m.id == chosen
                s = self.server.scene.add_icosphere(
                    f"/marks/{m.id}", radius=0.009 if is_chosen else 0.007,
                    color=CHOSEN_RGB if is_chosen else MARK_RGB, subdivisions=2,
                    position=tuple(p + [0, 0, 0.004]))
                text = f"{m.id}" + (f" ✔ {m.label}" if is_chosen and m.label else "")
                lab = self.server.scene.add_label(f"/marks/{m.id}/label", text,
                                                  position=(0.0, 0.0, 0.012),
                                                  anchor="bottom-center",
                                                  font_screen_scale=1.3 if is_chosen else 1.0)
                if on_click is not None:
                    s.on_click(self._clicked(on_click, m.id))
                self._marks += [lab, s]

    def draw_grasps(self, grasps: Sequence[GraspCandidate], selected: int,
                    on_click: Callable[[int], None] | None = None,
                    refused: Sequence[GraspCandidate] = (),
                    push: PushCandidate | None = None) -> None:
        """The candidates, best first (``selected`` highlighted, knobs clickable); with
        none, the best ``refused`` ones in grey, to show where the grasper looked, and the
        ``push`` Execute would make as an orange arrow (``/grasps/push``)."""
        with self._lock:
            for seg, knob in self._grasps:
                seg.remove()
                knob.remove()
            for seg in self._refused:
                seg.remove()
            self._grasps, self._refused = [], []
            for k, g in enumerate(refused if not grasps else ()):
                segs, _ = gripper_outline(g)
                self._refused.append(self.server.scene.add_line_segments(
                    f"/grasps/refused_{k}", segs.astype(np.float32), REFUSED_GRASP_RGB,
                    thickness=0.0012))
            if push is not None and not grasps:
                self._refused.append(self.server.scene.add_line_segments(
                    "/grasps/push", push_arrow(push).astype(np.float32), PUSH_RGB,
                    thickness=0.004))
            for k, g in enumerate(grasps[:self.max_grasps]):
                segs, knob_p = gripper_outline(g)
                seg = self.server.scene.add_line_segments(
                    f"/grasps/{k}", segs.astype(np.float32), GRASP_RGB, thickness=0.0015)
                knob = self.server.scene.add_icosphere(
                    f"/grasps/{k}_knob", radius=0.005, color=GRASP_RGB, subdivisions=1,
                    position=tuple(knob_p))
                if on_click is not None:
                    knob.on_click(self._clicked(on_click, k))
                self._grasps.append((seg, knob))
            self.select_grasp(selected)

    def select_grasp(self, selected: int) -> None:
        with self._lock:
            for k, (seg, knob) in enumerate(self._grasps):
                chosen = k == selected
                rgb = GRASP_SELECTED_RGB if chosen else GRASP_RGB
                seg.colors = np.broadcast_to(np.asarray(rgb, np.uint8),
                                             (len(seg.points), 2, 3)).copy()
                seg.thickness = 0.004 if chosen else 0.0012
                knob.color = rgb
                knob.radius = 0.008 if chosen else 0.005

    def clear_proposal(self) -> None:
        with self._lock:
            self.draw_marks(None, (), None)
            self.draw_grasps((), 0)
            self.draw_graph(None, (), ())
            self._mask = None
            self._apply_colours()

    # ------------------------------------------------------------------ occlusion graph

    def draw_graph(self, obs: Observation | None, marks: Sequence[Mark],
                   edges: Sequence[tuple[int, int, tuple[int, int, int]]],
                   lift: float = 0.02) -> None:
        """Arrows a -> b (a lies on b) between the marks' points, each in its colour;
        empty ``edges`` (or no observation): remove them."""
        with self._lock:
            if self._graph is not None:
                self._graph.remove()
                self._graph = None
            at = {m.id: p for m, p in zip(marks, mark_points(obs, marks))} if obs else {}
            segs, cols = [], []
            for a, b, rgb in edges:
                if a in at and b in at:
                    segs.append(arrow_segments(at[a], at[b], lift))
                    cols.append(np.broadcast_to(np.asarray(rgb, np.uint8), (3, 2, 3)))
            if segs:
                self._graph = self.server.scene.add_line_segments(
                    "/graph", np.concatenate(segs).astype(np.float32),
                    np.concatenate(cols), thickness=0.003)

    # ------------------------------------------------------------------ truth

    def draw_truth(self, labels: Sequence[tuple[str, np.ndarray]]) -> None:
        """Ground-truth labels: (text, world position) pairs (empty: remove them)."""
        with self._lock:
            for h in self._truth:
                h.remove()
            self._truth = [self.server.scene.add_label(f"/truth/{k}", text, position=tuple(p),
                                                       anchor="top-left")
                           for k, (text, p) in enumerate(labels)]

    # ------------------------------------------------------------------ simulated objects

    def draw_objects(self, poses: dict[int, np.ndarray], model: Callable[[int], Any]) -> None:
        """Show objects out of the red bin at ``poses`` (T_world_obj); hide the others."""
        with self._lock:
            for i in [i for i in self._objects if i not in poses]:
                self._objects.pop(i).remove()
            for i, T in poses.items():
                h = self._objects.get(i)
                if h is None:
                    m = model(i)
                    mesh = trimesh.Trimesh(m.mesh.vertices, m.mesh.faces, process=False)
                    mesh.visual.face_colors = np.c_[np.asarray(m.face_rgb, np.uint8),
                                                    np.full(len(m.face_rgb), 255, np.uint8)]
                    h = self._objects[i] = self.server.scene.add_mesh_trimesh(
                        f"/sim_objects/{i}", mesh)
                h.wxyz = wxyz_from_matrix(T)
                h.position = tuple(np.asarray(T)[:3, 3])

    def clear_objects(self) -> None:
        self.draw_objects({}, lambda i: None)
