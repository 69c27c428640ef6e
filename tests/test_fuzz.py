"""Property-based fuzz of the untrusted inputs (a few hundred inputs each; ``freegrasp
bench fuzz`` runs 10 000+): a result or a typed FreeGraspError, never a traceback."""

from __future__ import annotations

import json

import pytest

from pipeline.tools.fuzz import check_scene_json, fuzz_instructions, fuzz_scene_json


@pytest.fixture(scope="module")
def scene_doc(tmp_path_factory: pytest.TempPathFactory) -> dict:
    from scenes.generate import generate_scene
    from scenes.scene_store import write_scene_folder
    from scenes.views import observe

    scene = generate_scene(3, n_objects=6)
    folder = write_scene_folder(tmp_path_factory.mktemp("fuzz"), 3, scene, [observe(scene)])
    return json.loads((folder / "scene.json").read_text())


@pytest.mark.slow
def test_scene_json_fuzz_gives_scenes_or_dataset_errors(scene_doc: dict) -> None:
    r = fuzz_scene_json(scene_doc, examples=300, seed=0)
    assert r.examples == 300
    assert set(r.outcomes) <= {"result", "DatasetError"}, r.outcomes
    # the strategy reaches both sides: damage that is refused, and damage that is harmless
    assert r.outcomes["DatasetError"] > 100 and r.outcomes["result"] > 0, r.outcomes


def test_the_check_itself_fails_on_an_untyped_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import scenes.scene_store as store

    def broken(d, source="scene.json"):
        raise TypeError("boom")

    monkeypatch.setattr(store, "scene_from_json", broken)
    with pytest.raises(TypeError):
        check_scene_json({})


@pytest.mark.slow
def test_instruction_fuzz_gives_decisions() -> None:
    r = fuzz_instructions(examples=200, seed=0)
    assert r.examples == 200
    statuses = {"ok", "not_found", "ambiguous", "invalid_instruction"}
    assert set(r.outcomes) <= statuses | {"BackendError"}, r.outcomes
    assert r.outcomes["invalid_instruction"] > 0 and r.outcomes["ok"] + r.outcomes["ambiguous"] > 0

