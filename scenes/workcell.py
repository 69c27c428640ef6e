"""The fixed world: a table, a red source bin and a blue destination bin.

World frame: origin at the robot base on the table top, z up, +x away from the robot
towards the red bin. Table top at z = 0. All lengths in [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

RED_BIN_RGB = (170, 30, 30)
BLUE_BIN_RGB = (30, 70, 170)
TABLE_RGB = (150, 140, 125)


@dataclass(frozen=True)
class Bin:
    """An open box on the table. ``centre`` (x, y) of its floor [m]; inner size and wall
    height [m]; ``wall`` thickness [m]."""

    name: str
    centre: tuple[float, float]
    inner_x: float
    inner_y: float
    wall_height: float
    wall: float
    floor: float
    rgb: tuple[int, int, int]

    @property
    def floor_z(self) -> float:
        """Height of the inner floor surface [m]."""
        return self.floor

    def boxes(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The bin as (centre (3,), extents (3,)) boxes in the world frame: floor + 4 walls."""
        cx, cy = self.centre
        ox, oy = self.inner_x + 2 * self.wall, self.inner_y + 2 * self.wall
        h = self.wall_height
        out = [(np.array([cx, cy, self.floor / 2]), np.array([ox, oy, self.floor]))]
        zc = self.floor + h / 2
        for s in (-1, 1):
            out.append((np.array([cx + s * (self.inner_x + self.wall) / 2, cy, zc]),
                        np.array([self.wall, oy, h])))
            out.append((np.array([cx, cy + s * (self.inner_y + self.wall) / 2, zc]),
                        np.array([self.inner_x, self.wall, h])))
        return out

    def contains_xy(self, p: np.ndarray, margin: float = 0.0) -> bool:
        """Whether world point ``p`` lies inside the inner footprint shrunk by ``margin``."""
        return bool(abs(p[0] - self.centre[0]) <= self.inner_x / 2 - margin
                    and abs(p[1] - self.centre[1]) <= self.inner_y / 2 - margin)

    def meshes(self) -> list[trimesh.Trimesh]:
        out = []
        for c, e in self.boxes():
            m = trimesh.creation.box(extents=e)
            m.apply_translation(c)
            out.append(m)
        return out


@dataclass(frozen=True)
class Workcell:
    """Table and bins. The robot base sits at the world origin on the table top."""

    red_bin: Bin
    blue_bin: Bin
    table_centre: tuple[float, float]
    table_size: tuple[float, float]
    table_thickness: float

    @classmethod
    def default(cls) -> Workcell:
        """The paper-like cell: red bin in front of the robot, blue bin to its right.

        The red bin's 0.30 x 0.40 m floor spans x 0.35..0.65, y -0.20..0.20, inside
        ThinkGrasp's UR5e workspace (x 0.276..0.724, y -0.224..0.224).
        """
        red = Bin("red_bin", (0.50, 0.0), 0.30, 0.40, 0.10, 0.01, 0.01, RED_BIN_RGB)
        blue = Bin("blue_bin", (0.15, -0.45), 0.30, 0.24, 0.08, 0.01, 0.01, BLUE_BIN_RGB)
        return cls(red, blue, (0.35, -0.1), (1.3, 1.3), 0.04)

    def table_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Table slab as (centre, extents); its top face is z = 0."""
        cx, cy = self.table_centre
        sx, sy = self.table_size
        return np.array([cx, cy, -self.table_thickness / 2]), np.array([sx, sy, self.table_thickness])

    def static_meshes(self) -> list[tuple[trimesh.Trimesh, tuple[int, int, int]]]:
        """Everything fixed, as (world-frame mesh, sRGB colour) pairs, for rendering."""
        c, e = self.table_box()
        table = trimesh.creation.box(extents=e)
        table.apply_translation(c)
        out = [(table, TABLE_RGB)]
        for b in (self.red_bin, self.blue_bin):
            out.extend((m, b.rgb) for m in b.meshes())
        return out
