"""Each GUI panel against a live viser server on a free port (controller on fakes)."""

from __future__ import annotations

import urllib.request
from pathlib import Path

import numpy as np
import pytest
from console_fakes import click, fake_scene

from console.app import ConsoleApp
from console.session import read_steps
from scenes.freegraspdata import Scenario, write_parquet
from scenes.metagraspnet import encode_png


def _run(app: ConsoleApp, instruction: str) -> None:
    app.instruction.text.value = instruction
    click(app.instruction.run_step)
    assert app.ctl.wait(30)


def test_server_serves_the_page(make_app) -> None:
    app = make_app()
    with urllib.request.urlopen(app.url, timeout=10) as r:
        assert r.status == 200 and b"<html" in r.read(2000).lower()


def test_status_panel_shows_busy_then_ready(make_app) -> None:
    app = make_app()
    assert app.status.text.content.startswith("**Ready**")
    assert "seed 0" in app.status.text.content and not app.status.bar.visible
    import threading

    gate = threading.Event()
    app.ctl.world.gate = gate
    _run(app, "the mug")
    click(app.execute.approve)
    app.ctl.wait(30)
    click(app.execute.execute)
    assert app.status.bar.visible and "Busy: **Execute**" in app.status.text.content
    # every action button is disabled while it runs, the stop button is not
    for b in (app.instruction.run_step, app.instruction.run_target, app.execute.approve,
              app.execute.execute, app.scene.new, app.scene.reset, app.decision.override,
              app.backends.apply):
        assert b.disabled, b.label
    assert not app.execute.stop.disabled
    gate.set()
    app.ctl.wait(30)
    assert not app.status.bar.visible and not app.instruction.run_step.disabled


def test_instruction_and_decision_panels(make_app) -> None:
    app = make_app()
    _run(app, "the mug")
    text = app.decision.text.content
    assert "**Mark 4** — mug — the **target**" in text and "'mug' is named" in text
    assert "Times [s]" in text and "decision" in text
    assert app.decision.image.image.shape == app.ctl.proposal.marked.shape
    assert app.decision.marks.options == ("1: rubik's cube", "2: sponge", "3: rubik's cube", "4: mug")
    assert app.decision.marks.value == "4: mug"
    app.decision.marks.value = "2: sponge"
    click(app.decision.override)
    app.ctl.wait(30)
    assert app.ctl.proposal.decision.mark_id == 2
    assert "overridden by the operator" in app.decision.text.content
    # re-run with an edited instruction
    app.instruction.text.value = "the rubik's cube"
    click(app.decision.rerun)
    app.ctl.wait(30)
    assert "**Mark 1**" in app.decision.text.content


def test_empty_instruction_notifies_and_keeps_serving(make_app) -> None:
    app = make_app()
    _run(app, "")
    assert any("type an instruction" in body for _, _, _, body in app.notifications)
    _run(app, "explode")
    assert any(lv == "error" and "exploded" in body for _, lv, _, body in app.notifications)
    with urllib.request.urlopen(app.url, timeout=10) as r:
        assert r.status == 200


def test_grasp_panel_selects_candidates(make_app) -> None:
    app = make_app()
    _run(app, "the mug")
    opts = app.grasps.choice.options
    assert len(opts) == 3 and opts[0].startswith("1: score 1.00")
    app.grasps.choice.value = opts[2]  # set by the server: ignored
    app.grasps.choice.value = opts[0]
    assert app.ctl.grasp_index == 0
    app.grasps.choice._impl.value = opts[1]  # as a browser edit
    click(app.grasps.choice)
    assert app.ctl.grasp_index == 1 and "selected **2**" in app.grasps.text.content
    # a click on a grasp knob in 3D selects it too
    app.draw._grasps[2][1]._impl.click_cb[0].callback(None)
    assert app.ctl.grasp_index == 2 and app.grasps.choice.value == opts[2]


def test_execute_panel_flow_and_double_click(make_app) -> None:
    app = make_app()
    assert app.execute.approve.disabled and app.execute.execute.disabled
    _run(app, "the mug")
    assert not app.execute.approve.disabled and app.execute.execute.disabled
    click(app.execute.approve)
    app.ctl.wait(30)
    assert not app.execute.execute.disabled
    click(app.execute.execute)
    click(app.execute.execute)  # double click: refused (busy, or executed already)
    app.ctl.wait(30)
    click(app.execute.execute)
    app.ctl.wait(30)
    assert app.ctl.world.picks == [4]
    assert "**placed in the blue bin**" in app.execute.text.content
    assert app.execute.execute.disabled and app.execute.approve.disabled
    # the placed mug is drawn from the simulation in the blue bin
    assert 4 in app.draw._objects
    app.execute.speed.value = "2x"
    assert app.ctl.speed == 2.0


def test_marks_are_clickable_in_3d(make_app) -> None:
    app = make_app()
    _run(app, "the mug")
    spheres = [h for h in app.draw._marks if h.name.endswith("/3")]
    assert spheres
    spheres[0]._impl.click_cb[0].callback(None)
    app.ctl.wait(30)
    assert app.ctl.proposal.decision.mark_id == 3 and app.ctl.operator == "overridden"


def test_scene_panel_new_reset_and_ground_truth(make_app) -> None:
    app = make_app()
    app.scene.seed.value = 5
    click(app.scene.new)
    app.ctl.wait(30)
    assert app.ctl.source.seed == 5
    app.ctl.target = 2
    app.scene.truth.value = True
    tt = app.scene.truth_text.content
    assert app.scene.truth_text.visible and "Acceptable first picks" in tt
    assert "3 (rubik's cube)" in tt and "3→2" in tt
    assert app.scene.truth_image.visible and app.scene.truth_image.image.shape[1] > 320
    assert any(h.text.startswith("#2 sponge (target)") for h in app.draw._truth)
    app.scene.truth.value = False
    assert not app.draw._truth and not app.scene.truth_text.visible
    click(app.scene.reset)
    app.ctl.wait(30)
    assert app.ctl.proposal is None


def _fake_dataset(root: Path, simulated: bool) -> None:
    """Two rows of one scene; with ``simulated`` a scenes/scene3/ folder (ours), else only
    npz masks (as the real FreeGraspData)."""
    from console_fakes import SMALL

    from scenes.scene_store import write_scene_folder
    from scenes.views import default_camera, observe

    scene = fake_scene()
    view = observe(scene, default_camera(scene.workcell, SMALL))
    rows = [Scenario(encode_png(view.rgb), 3, 1, "the sponge under the cube", (2,), "Medium",
                     True, "0"),
            Scenario(encode_png(view.rgb), 3, 1, "the yellow sponge", (2,), "Medium", True, "1")]
    write_parquet(root / "freegraspdata.parquet", rows)
    (root / "npz_file").mkdir(parents=True)
    np.savez_compressed(root / "npz_file" / "3.npz", instances_objects=view.instances.astype(np.uint8),
                        occlusion=view.fractions.astype(np.float32), object_ids=view.object_ids)
    if simulated:
        write_scene_folder(root / "scenes", 3, scene, [view])


def test_dataset_panel_loads_a_simulated_scenario(make_app, tmp_path: Path) -> None:
    _fake_dataset(tmp_path / "ours", simulated=True)
    app = make_app()
    app.dataset.folder.value = str(tmp_path / "ours")
    click(app.dataset.open)
    app.ctl.wait(30)
    assert "**Row 0** of 2" in app.dataset.preview.content
    assert "*also:* the yellow sponge" in app.dataset.preview.content
    # the scenario picker: the categories present, their rows with the instructions
    assert app.dataset.category.options == ("all", "Medium with ambiguity")
    assert app.dataset.scenario.options == ("0: Medium with ambiguity · the sponge under the cube",
                                            "1: Medium with ambiguity · the yellow sponge")
    app.dataset.scenario.value = app.dataset.scenario.options[1]
    assert app.dataset.row.value == 1 and "**Row 1** of 2" in app.dataset.preview.content
    app.dataset.scenario.value = app.dataset.scenario.options[0]
    click(app.dataset.load)
    app.ctl.wait(30)
    assert app.ctl.source.kind == "dataset" and app.ctl.target == 2
    assert app.instruction.text.value == "the sponge under the cube"
    assert app.ctl.worlds.made[-1][0] == "folder"


def test_dataset_panel_shows_a_real_image_row(make_app, tmp_path: Path) -> None:
    _fake_dataset(tmp_path / "real", simulated=False)
    app = make_app()
    app.ctl.open_dataset(tmp_path / "real")
    app.ctl.wait(30)
    app.dataset.row.value = 1
    assert "image only (real)" in app.dataset.preview.content
    click(app.dataset.load)
    app.ctl.wait(30)
    assert app.ctl.source.kind == "image" and app.ctl.image_only is not None
    assert app.instruction.run_step.disabled and app.execute.home.disabled
    assert "real FreeGraspData image" in app.decision.text.content
    assert app.draw._cloud is None
    app.scene.truth.value = True
    assert "Acceptable first picks" in app.scene.truth_text.content
    _run(app, "the sponge")
    assert any("no simulated scene" in body for _, _, _, body in app.notifications)


def test_backend_panel_applies_and_reports_errors(make_app, monkeypatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    app = make_app()
    assert "reasoner **names**" in app.backends.text.content
    assert app.backends.checked.wait(60) and app.backends.checking.content == ""
    # only usable backends are offered: "openai" needs a key, "molmo-api" a local server
    assert app.backends.stages["reasoner"].options == (
        "geometric", "oracle", "thinkgrasp-style", "random-free", "oracle-graph")
    assert "molmo-api" in app.backends.stages["localizer"].options
    app.backends.stages["reasoner"].value = "oracle"
    app.backends.stages["segmenter"].value = "oracle"
    click(app.backends.apply)
    app.ctl.wait(60)
    assert app.ctl.pipeline.backends["reasoner"] == "oracle"
    assert "reasoner **oracle**" in app.backends.text.content
    from pipeline.backends import BackendChoice

    app.ctl.set_backends(BackendChoice(localizer="molmo-nonexistent"))
    app.ctl.wait(30)
    assert any("valid: oracle, depth" in body for _, _, _, body in app.notifications)
    assert app.ctl.pipeline.backends["reasoner"] == "oracle"  # kept


def test_backend_panel_offers_more_once_checked_and_says_why_not(make_app, monkeypatch) -> None:
    """The check runs beside the console: until it ends only the backends in use are
    offered; a check that fails keeps them and says so."""
    import threading

    import pipeline.tools.doctor as doctor

    real, release = doctor.diagnose, threading.Event()

    def slow(choice):
        assert release.wait(30)
        return real(choice)

    monkeypatch.setattr(doctor, "diagnose", slow)
    app = make_app()  # started: the scene shown, the backends warm
    assert app.backends.stages["reasoner"].options == (app.ctl.choice.reasoner,)
    assert "Checking" in app.backends.checking.content and not app.backends.checked.is_set()
    release.set()
    assert app.backends.checked.wait(60) and app.backends.checking.content == ""
    assert len(app.backends.stages["reasoner"].options) > 1

    def broken(choice):
        raise OSError("disk gone")

    monkeypatch.setattr(doctor, "diagnose", broken)
    other = make_app()
    assert other.backends.checked.wait(60)
    assert "Could not check the other backends (disk gone)" in other.backends.checking.content
    assert other.backends.stages["reasoner"].options == (other.ctl.choice.reasoner,)


def test_annotate_panel_saves_with_the_step(make_app) -> None:
    app = make_app()
    _run(app, "the mug")
    sid = app.ctl.step_id
    assert app.annotate.selected_step() == sid
    assert app.annotate.correct_mark.options[1:] == app.decision.marks.options
    app.annotate.kinds["wrong target"].value = True
    app.annotate.note.value = "I meant the cube"
    app.annotate.correct_mark.value = "1: rubik's cube"
    app.annotate.correct_grasp.value = app.annotate.correct_grasp.options[2]
    app.annotate.target_mark.value = "1: rubik's cube"
    click(app.annotate.save)
    ann = read_steps(app.ctl.recorder.folder)[-1]["annotation"]
    assert ann["failures"] == ["wrong target"] and ann["note"] == "I meant the cube"
    assert ann["correct_mark"] == 1 and ann["correct_instance"] == 1
    assert ann["correct_grasp"] == 1 and ann["target_instance"] == 1
    assert "Saved step" in app.annotate.text.content
    # executing the step keeps the annotation; the step list follows new steps
    click(app.execute.approve)
    app.ctl.wait(30)
    click(app.execute.execute)
    app.ctl.wait(30)
    line = read_steps(app.ctl.recorder.folder)[-1]
    assert line["status"] == "executed" and line["annotation"]["note"] == "I meant the cube"
    assert app.annotate.note.value == "I meant the cube"
    assert "(annotated)" in app.annotate.step.value


@pytest.mark.slow
def test_robot_view_animates_from_joint_states(make_app) -> None:
    app = make_app(robot=True, dt=0.02)
    assert app.robot.actuated[:6] == ("shoulder_pan_joint", "shoulder_lift_joint",
                                      "elbow_joint", "wrist_1_joint", "wrist_2_joint",
                                      "wrist_3_joint")
    n0 = app.robot.updates
    _run(app, "the mug")
    click(app.execute.approve)
    app.ctl.wait(30)
    click(app.execute.execute)
    app.ctl.wait(30)
    assert app.robot.updates >= n0 + 8  # 12 states in 0.24 s, throttled to 60 Hz


def test_the_decision_panel_shows_each_model_call() -> None:
    from console.step_text import MAX_SHOWN_CHARS, model_calls_markdown
    from pipeline.vlm import ModelCall, ModelRequest

    req = ModelRequest("gpt-4o", "https://api.openai.com/v1", "system", "Grasp the mug " * 100)
    ok = ModelCall(req, text='{"mark_id": 3}', prompt_tokens=812, completion_tokens=41,
                   latency_s=2.345)
    failed = ModelCall(req, error="rate-limited after 2 retries", error_kind="rate_limited")
    md = model_calls_markdown([ok, failed])
    assert "**Model call 1**: gpt-4o at https://api.openai.com/v1 · 812 + 41 tokens · 2.35 s" in md
    assert '{"mark_id": 3}' in md and "**failed**: rate-limited after 2 retries" in md
    assert "Grasp the mug " * 3 in md and len(md) < 4 * MAX_SHOWN_CHARS  # prompts are cut


def test_the_3d_view_shows_what_the_reasoner_believed(make_app) -> None:
    """The estimated occlusion graph as arrows between marks (the chain highlighted); with
    ground truth shown, agreed and not-there edges against the simulator's graph (the
    fake scene's second cube, mark 3, lies on the sponge, mark 2)."""
    import json
    from dataclasses import replace

    from console.scene_draw import AGREED_RGB, BELIEVED_RGB, CHAIN_RGB, SPURIOUS_RGB

    app = make_app()
    _run(app, "the sponge")
    state = app.ctl.state
    p = state.proposal
    raw = json.dumps({"occlusion": [[3, 2, 30.0, 0.02], [4, 1, 5.0, 0.006]],
                      "plan": {"target": 2, "pick": 3, "chain": [3, 2]}})
    believed = replace(state, proposal=replace(p, decision=replace(p.decision, raw=raw)))

    def colours() -> list[tuple[int, ...]]:
        g = app.draw._graph
        return [] if g is None else sorted({tuple(int(c) for c in seg[0]) for seg in g.colors})

    assert colours() == []  # the fake reasoner's answer holds no graph
    app._draw_graph(believed)
    assert len(app.draw._graph.points) == 2 * 3  # two arrows of three strokes
    assert colours() == sorted([CHAIN_RGB, BELIEVED_RGB])
    app.scene.truth.value = True
    app._draw_graph(believed)
    assert colours() == sorted([AGREED_RGB, SPURIOUS_RGB])
