"""``scenes show``: figure layout and highlighting, for our folders and FreeGraspData."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
from scene_builders import box_scene

from scenes.errors import DatasetError
from scenes.scene_store import write_scene_folder
from scenes.show import FIRST_PICK_BGR, TARGET_BGR, compose, layout
from scenes.show_dataset import graph_from_npz_occlusion, show_scene
from scenes.views import observe


@pytest.fixture(scope="module")
def ours(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("show")
    scene = box_scene([("rubik's cube", 0.06, (0.5, 0.0, 0.04)),
                       ("rubik's cube", 0.06, (0.52, 0.02, 0.103)),
                       ("banana", 0.18, (0.42, -0.1, 0.04))])
    write_scene_folder(root / "scenes", 4, scene, [observe(scene)])
    return root


def test_show_our_scene_highlights_target_and_first_pick(ours: Path, tmp_path: Path) -> None:
    out = show_scene(ours, 4, tmp_path / "fig.png", target=1)
    img = cv2.imread(str(out))
    assert img.shape == (480, 640 + 640, 3)
    right = img[:, 640:]
    # the graph panel draws the target node gold and its first pick (object 2) green
    assert (np.all(right == TARGET_BGR, axis=-1)).sum() > 100
    assert (np.all(right == FIRST_PICK_BGR, axis=-1)).sum() > 100
    # the image panel outlines the target in gold too
    assert (np.all(img[:, :640] == TARGET_BGR, axis=-1)).sum() > 50


def test_layout_puts_occluders_above(ours: Path) -> None:
    from scenes.metagraspnet import read_view

    v = read_view(ours / "scenes" / "scene4")
    pos = layout(v.graph, {1: 0.0, 2: 1.0, 3: 2.0}, 600, 400)
    assert pos[2][1] < pos[1][1]  # 2 lies on 1: drawn in the row above
    fig = compose(v.rgb, v.instances, v.graph, {}, None, ())
    assert fig.shape[1] == 1280


def test_order_matrix_in_freegraspdata_npz() -> None:
    M = np.zeros((3, 3))
    M[0, 2] = -1  # 3 occludes 1
    g = graph_from_npz_occlusion(M, [1, 2, 3])
    assert [e[:2] for e in g.edges()] == [(3, 1)]
    F = np.array([[0, 0.2, 0], [0, 0, 0.005], [0, 0, 0]])
    assert [e[:2] for e in graph_from_npz_occlusion(F, [1, 2, 3]).edges()] == [(1, 2)]
    with pytest.raises(DatasetError, match="square"):
        graph_from_npz_occlusion(np.zeros((2, 3)), [1, 2])


def test_show_unknown_scene_says_which_exist(ours: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError):
        show_scene(tmp_path, 99, tmp_path / "x.png")
