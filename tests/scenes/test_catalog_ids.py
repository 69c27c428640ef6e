"""Semantic class ids are fixed (a golden copy here), not derived from import order, and
every dataset build stores the map it used."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from scenes.catalog import class_index, class_names
from scenes.class_ids import CLASS_IDS

GOLDEN = {'banana': 1, 'apple': 2, 'orange': 3, 'lemon': 4, 'pear': 5, 'carrot': 6, 'juice box': 7, 'soda can': 8, 'ketchup bottle': 9, "rubik's cube": 10, 'toy car': 11, 'tennis ball': 12, 'rubber duck': 13, 'teddy bear': 14, 'lego brick': 15, 'dice': 16, 'toy block': 17, 'mug': 18, 'cup': 19, 'bowl': 20, 'spoon': 21, 'marker': 22, 'pen': 23, 'glue stick': 24, 'eraser': 25, 'book': 26, 'sponge': 27, 'spray bottle': 28, 'toothbrush': 29, 'remote control': 30, 'water bottle': 31, 'stapler': 32, 'screwdriver': 33, 'hammer': 34, 'wrench': 35, 'pliers': 36, 'scissors': 37, 'tape roll': 38, 'padlock': 39, 'battery': 40}


def test_the_ids_are_the_golden_ones() -> None:
    assert CLASS_IDS == GOLDEN
    assert all(class_index(name) == i for name, i in GOLDEN.items())


def test_every_class_has_one_unique_id() -> None:
    assert set(class_names()) == set(CLASS_IDS)
    assert len(set(CLASS_IDS.values())) == len(CLASS_IDS) and min(CLASS_IDS.values()) == 1


def test_the_semantic_map_uses_them() -> None:
    from scenes.generate import generate_scene
    from scenes.views import observe

    v = observe(generate_scene(2, n_objects=5))
    for o in v.scene.objects:
        mask = v.instances == o.instance
        if mask.any():
            assert set(np.unique(v.semantic[mask]).tolist()) == {GOLDEN[o.class_name]}
    assert (v.semantic[v.instances == 0] == 0).all()


def test_a_build_stores_the_map(small_dataset) -> None:
    out, _ = small_dataset
    meta = json.loads((Path(out) / "dataset.json").read_text())
    assert meta["class_ids"] == GOLDEN
