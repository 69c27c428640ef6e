"""Pinhole RGB-D camera: intrinsics, pose, projection and deprojection.

Conventions (OpenCV): camera frame x right, y down, z forward (the optical axis); a pixel
``(u, v)`` is column ``u``, row ``v``, integer coordinates at pixel centres.
``p_world = T_world_cam @ p_cam``. Depth is the z coordinate in the camera frame [m]
(not the ray length); 0 or NaN means no measurement.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenes.errors import FreeGraspError


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: image size [px], focal lengths and principal point [px]."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width <= 0 or self.height <= 0 or self.fx <= 0 or self.fy <= 0:
            raise FreeGraspError(f"invalid intrinsics {self}: sizes and focal lengths must be > 0")

    @property
    def K(self) -> np.ndarray:
        """3x3 camera matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @classmethod
    def default_640x480(cls) -> Intrinsics:
        """640x480 with a 60 degree horizontal field of view, principal point at the centre."""
        fx = 320.0 / np.tan(np.radians(30.0))
        return cls(640, 480, fx, fx, 320.0, 240.0)

    @classmethod
    def realsense_d415_1280x720(cls) -> Intrinsics:
        """The paper's RealSense D415 colour stream at 1280x720 (released calibration)."""
        return cls(1280, 720, 912.481, 910.785, 644.943, 353.497)

    @classmethod
    def preset(cls, name: str) -> Intrinsics:
        """``'640x480'`` or ``'d415'`` (1280x720)."""
        presets = {"640x480": cls.default_640x480, "d415": cls.realsense_d415_1280x720}
        if name not in presets:
            raise FreeGraspError(f"unknown camera preset {name!r}; valid: {', '.join(presets)}")
        return presets[name]()

    def to_json(self) -> dict[str, float | int]:
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy,
                "cx": self.cx, "cy": self.cy}


@dataclass(frozen=True)
class Camera:
    """A posed pinhole camera. ``T_world_cam`` (4, 4) maps camera to world coordinates."""

    intrinsics: Intrinsics
    T_world_cam: np.ndarray

    def __post_init__(self) -> None:
        T = np.asarray(self.T_world_cam, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise FreeGraspError(f"T_world_cam must be a finite 4x4 matrix, got shape {T.shape}")
        object.__setattr__(self, "T_world_cam", T)

    @property
    def T_cam_world(self) -> np.ndarray:
        R, t = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        T = np.eye(4)
        T[:3, :3] = R.T
        T[:3, 3] = -R.T @ t
        return T

    @property
    def position(self) -> np.ndarray:
        """Optical centre in the world frame [m]."""
        return self.T_world_cam[:3, 3].copy()

    @classmethod
    def looking_down(cls, intrinsics: Intrinsics, target: np.ndarray, height: float) -> Camera:
        """Top-down camera ``height`` [m] above ``target`` (world point), optical axis -z_world.

        Image up (-y_cam) points along +x_world (away from a robot at the origin), so the
        image's right is -y_world.
        """
        R = np.column_stack([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = np.asarray(target, dtype=float) + np.array([0.0, 0.0, height])
        return cls(intrinsics, T)

    # ------------------------------------------------------------------ geometry

    def ray_directions_cam(self) -> np.ndarray:
        """(H, W, 3) directions through every pixel centre in the camera frame, z = 1."""
        k = self.intrinsics
        u, v = np.meshgrid(np.arange(k.width, dtype=np.float64), np.arange(k.height, dtype=np.float64))
        return np.stack([(u - k.cx) / k.fx, (v - k.cy) / k.fy, np.ones_like(u)], axis=-1)

    def project(self, p_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (N, 3) -> pixels (N, 2) as (u, v) floats, and depths (N,) [m]."""
        p = np.asarray(p_world, dtype=float).reshape(-1, 3)
        p_cam = p @ self.T_cam_world[:3, :3].T + self.T_cam_world[:3, 3]
        z = p_cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.intrinsics.fx * p_cam[:, 0] / z + self.intrinsics.cx
            v = self.intrinsics.fy * p_cam[:, 1] / z + self.intrinsics.cy
        return np.stack([u, v], axis=1), z

    def deproject(self, uv: np.ndarray, depth: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) with depths (N,) [m] -> world points (N, 3)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        z = np.asarray(depth, dtype=float).reshape(-1)
        k = self.intrinsics
        p_cam = np.stack([(uv[:, 0] - k.cx) / k.fx * z, (uv[:, 1] - k.cy) / k.fy * z, z], axis=1)
        return p_cam @ self.T_world_cam[:3, :3].T + self.T_world_cam[:3, 3]

    def depth_to_points(self, depth: np.ndarray, frame: str = "world") -> tuple[np.ndarray, np.ndarray]:
        """Depth image (H, W) [m] -> points (M, 3) in ``frame`` ('world' or 'cam') and the
        (M, 2) integer pixels (u, v) they came from; pixels without depth are skipped."""
        k = self.intrinsics
        if depth.shape != (k.height, k.width):
            raise FreeGraspError(f"depth has shape {depth.shape}, camera expects {(k.height, k.width)}")
        valid = np.isfinite(depth) & (depth > 0)
        v, u = np.nonzero(valid)
        z = depth[v, u].astype(float)
        p_cam = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z], axis=1)
        if frame == "cam":
            pts = p_cam
        elif frame == "world":
            pts = p_cam @ self.T_world_cam[:3, :3].T + self.T_world_cam[:3, 3]
        else:
            raise FreeGraspError(f"frame must be 'world' or 'cam', got {frame!r}")
        return pts, np.stack([u, v], axis=1)

    def point_cloud(self, rgb: np.ndarray, depth: np.ndarray, frame: str = "world"):  # -> o3d PointCloud
        """Coloured open3d point cloud of an RGB-D view, in ``frame`` [m]."""
        from scenes.o3d import open3d as o3d

        pts, uv = self.depth_to_points(depth, frame)
        pcd = o3d.geometry.PointCloud()
        pcd.points = o3d.utility.Vector3dVector(pts)
        pcd.colors = o3d.utility.Vector3dVector(rgb[uv[:, 1], uv[:, 0]].astype(float) / 255.0)
        return pcd

    def to_json(self) -> dict:
        return {**self.intrinsics.to_json(), "T_world_cam": self.T_world_cam.tolist()}

    @classmethod
    def from_json(cls, d: dict) -> Camera:
        k = Intrinsics(int(d["width"]), int(d["height"]), float(d["fx"]), float(d["fy"]),
                       float(d["cx"]), float(d["cy"]))
        return cls(k, np.asarray(d["T_world_cam"], dtype=float))


def add_depth_noise(
    depth: np.ndarray, rng: np.random.Generator, sigma: float = 0.001, dropout: float = 0.0
) -> np.ndarray:
    """Depth [m] with Gaussian noise whose std grows with depth squared (``sigma`` [m] at
    1 m, a structured-light sensor's behaviour) and a ``dropout`` fraction of pixels set NaN."""
    noisy = depth + rng.normal(0.0, 1.0, depth.shape) * sigma * depth**2
    if dropout > 0:
        noisy = np.where(rng.random(depth.shape) < dropout, np.nan, noisy)
    return noisy.astype(np.float32)
