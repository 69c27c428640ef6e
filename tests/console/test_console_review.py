"""Read-only review of recordings: a console session read back step by step (images,
RGB-D and camera, marks, grasps), the failure filters, the reviewer's verdicts beside the
recording (never in it), the review page's panels, and the clear errors of bad paths."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from console_fakes import record_session

from console.cli import main
from console.recording import (
    REVIEW_FILE,
    RecordedStep,
    ReviewNotes,
    beliefs,
    open_recording,
    step_markdown,
    true_mark_edges,
)
from pipeline.storage import DEPTH_UNIT, decode_depth_png, encode_depth_png
from scenes.errors import DatasetError


def _digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())
            if p.name != REVIEW_FILE}


def test_depth_png_round_trip_within_its_unit() -> None:
    rng = np.random.default_rng(3)
    depth = rng.uniform(0.2, 1.6, (30, 40)).astype(np.float32)
    depth[3, 4] = np.nan  # no reading
    depth[5, 6] = 0.0
    back = decode_depth_png(encode_depth_png(depth), "test")
    ok = np.isfinite(depth) & (depth > 0)
    assert np.all(np.isnan(back[~ok])) and np.isfinite(back[ok]).all()
    assert np.abs(back[ok] - depth[ok]).max() <= DEPTH_UNIT / 2 + 1e-7
    with pytest.raises(DatasetError, match="not a 16-bit depth PNG"):
        decode_depth_png(b"junk", "step0_depth.png")


def test_a_session_reads_back_as_it_was_recorded(make_controller) -> None:
    ctl = record_session(make_controller)
    folder = ctl.recorder.folder
    lines = [json.loads(t) for t in (folder / "steps.jsonl").read_text().splitlines()]
    rec = open_recording(folder)
    assert rec.kind == "session" and len(rec.steps) == len(lines) == 4
    titles = [s.title() for s in rec.steps]
    assert len(set(titles)) == 4 and titles[0].startswith("#0 ep")
    first = rec.steps[0]
    assert first.status == "executed" and "placed" in titles[0]
    # marks and grasps as recorded; the 3D view from the recorded RGB-D and camera
    assert [(m.id, m.uv) for m in first.marks()] == [
        (m["id"], tuple(m["uv"])) for m in lines[0]["record"]["marks"]]
    g = first.grasps()
    assert len(g) == 3 and np.allclose(g[0].T_world_grasp,
                                       lines[0]["record"]["grasps"][0]["T_world_grasp"])
    obs = first.observation()
    assert obs is not None and obs.truth is None and obs.depth.shape == obs.rgb.shape[:2]
    assert np.allclose(obs.camera.T_world_cam, ctl.obs.camera.T_world_cam)
    assert np.isfinite(obs.depth).mean() > 0.9
    assert first.mask() is not None and first.mask().sum() == lines[0]["record"]["mask"]["area"]
    # the operator's annotation files the second step under S; the others have no failure
    assert [s.key for s in rec.filtered("S")] == ["step0001"]
    counts = rec.counts()
    assert counts["all"] == 4 and counts["S"] == 1 and counts["no failure"] == 3
    text = step_markdown(rec.steps[1])
    assert "\"the sponge\"" in text and "*Operator's annotation:* S" in text
    assert "the cube is on it" in text


def test_verdicts_go_beside_the_recording_and_refile_steps(make_controller) -> None:
    ctl = record_session(make_controller)
    folder = ctl.recorder.folder
    before = _digest(folder)
    rec = open_recording(folder)
    notes = ReviewNotes.load(folder)
    notes.save("step0000", ["M"], "the cup slipped", by="tab 1")
    notes.save("step0001", [], "the cube was right to take first")
    with pytest.raises(DatasetError, match="unknown failure kind"):
        notes.save("step0002", ["X"], "")
    assert _digest(folder) == before  # the recording is untouched
    # a torn last line (a crash while saving) is skipped; the save before it is kept
    path = folder / REVIEW_FILE
    path.write_bytes(path.read_bytes() + b'{"step": "step00')
    again = ReviewNotes.load(folder)
    assert again.verdicts() == {"step0000": ["M"], "step0001": []}
    again.save("step0003", ["other"], "")
    assert ReviewNotes.load(folder).verdicts()["step0003"] == ["other"]
    # the reviewer's verdict overrides the recorded one in the filters
    v = again.verdicts()
    assert [s.key for s in rec.filtered("M", v)] == ["step0000"]
    assert rec.filtered("S", v) == [] and rec.counts(v)["no failure"] == 2
    assert "*Your verdict" in step_markdown(rec.steps[0], again.notes["step0000"])


def test_the_review_page_shows_steps_and_files_verdicts(make_controller) -> None:
    from console.review import ReviewApp

    ctl = record_session(make_controller)
    folder = ctl.recorder.folder
    app = ReviewApp(open_recording(folder), port=0)
    try:
        assert app.step.options[0].startswith("#0") and len(app.step.options) == 4
        assert app.shown is not None and app.shown.key == "step0000"
        assert "Mark 4" in app.text.content and app.draw._cloud is not None
        assert len(app.draw._grasps) == 3
        app.filter.value = next(o for o in app.filter.options if o.startswith("S ("))
        assert [s.key for s in app.visible()] == ["step0001"] and app.shown.key == "step0001"
        assert app.kinds["S"].value  # the recorded annotation, ready to confirm or change
        app.kinds["S"].value, app.kinds["wrong target"].value = False, True
        app.note.value = "asked for the sponge, took the cube: right"
        app._on_save(SimpleNamespace(client=SimpleNamespace(client_id=7)))
        saved = ReviewNotes.load(folder).notes["step0001"]
        assert saved["failures"] == ["wrong target"] and saved["by"] == "tab 7"
        assert "wrong target (1)" in app.filter.options
        # nothing on the page can act: no robot, no run or execute controls
        assert not hasattr(app, "ctl") and not hasattr(app, "execute")
    finally:
        app.close()


def test_bad_recordings_are_clear_errors(tmp_path: Path, capsys) -> None:
    with pytest.raises(DatasetError, match="no such file or folder"):
        open_recording(tmp_path / "nothing")
    with pytest.raises(DatasetError, match="neither a console session"):
        open_recording(tmp_path)
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(DatasetError, match=r"not an episode\.json"):
        open_recording(tmp_path / "notes.txt")
    ep = tmp_path / "row3"
    ep.mkdir()
    (ep / "episode.json").write_text("{ torn")
    with pytest.raises(DatasetError, match=r"episode\.json: not readable JSON"):
        open_recording(ep / "episode.json")
    assert main(["console", "--episode", str(ep / "episode.json"), "--port", "0"]) == 2
    assert "not readable JSON" in capsys.readouterr().err
    (ep / "episode.json").write_text('{"steps": [{"index": 0}]}')
    with pytest.raises(DatasetError, match="step 0: the step record lacks instruction, marks, decision"):
        open_recording(ep)


@pytest.mark.slow
def test_console_session_of_a_recorded_folder_opens_the_review(make_controller) -> None:
    """``freegrasp console --session DIR`` on a folder holding a session serves the
    read-only review (no simulation starts) and stops on Ctrl+C."""
    import signal
    import subprocess
    import sys
    import urllib.request

    from console.app import free_port

    ctl = record_session(make_controller)
    folder = ctl.recorder.folder
    before = _digest(folder)
    port = free_port()
    exe = str(Path(sys.executable).with_name("freegrasp"))
    proc = subprocess.Popen([exe, "console", "--session", str(folder), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if "review ready" in line:
                break
        text = "".join(lines)
        assert f"FreeGrasp review (read-only): http://127.0.0.1:{port}" in text, text
        assert "4 steps of console session" in text
        with urllib.request.urlopen(f"http://127.0.0.1:{port}", timeout=10) as r:
            assert r.status == 200
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
    assert proc.returncode in (0, 130)
    assert _digest(folder) == before  # session.json included: the review starts no session


def _step_with_graph(truth: dict | None) -> RecordedStep:
    raw = json.dumps({"occlusion": [[3, 2, 40.0, 0.01], [4, 1, 9.0, 0.006]],
                      "plan": {"target": 2, "pick": 3, "chain": [3, 2]}})
    record = {"index": 0, "instruction": "the mug", "marks": [], "grasps": [],
              "decision": {"mark_id": 3, "class_name": "book", "is_target": False,
                           "status": "ok", "rationale": "the book lies on it", "raw": raw},
              "outcome": {"executed": False}}
    return RecordedStep("step0", None, record, {}, truth=truth)


def test_what_the_reasoner_believed_against_the_simulator_s_graph() -> None:
    from console.review import ReviewApp
    from console.scene_draw import AGREED_RGB, BELIEVED_RGB, CHAIN_RGB, MISSED_RGB, SPURIOUS_RGB

    # marks 1..4 stand for instances 11..14; truth: 13 on 12 (agreed), 12 on 11 (missed)
    truth = {"mark_instances": {"1": 11, "2": 12, "3": 13, "4": 14},
             "edges": [[13, 12, 0.4], [12, 11, 0.2]]}
    step = _step_with_graph(truth)
    b = beliefs(step.record)
    assert b.edges == ((3, 2), (4, 1)) and b.chain == (3, 2) and b.target == 2
    assert true_mark_edges(step.truth) == {(3, 2), (2, 1)}
    assert true_mark_edges(None) is None
    text = step_markdown(step)
    assert "*Occlusion believed (mark on mark):* 3 on 2, 4 on 1 · *chain:* 3 → 2" in text
    assert "*missed:* 2 on 1 · *not there:* 4 on 1" in text
    assert beliefs({"decision": {"raw": "a VLM's free text"}}) is None
    edges = ReviewApp.graph_edges(SimpleNamespace(truth=SimpleNamespace(value=False)), step)
    assert edges == [(3, 2, CHAIN_RGB), (4, 1, BELIEVED_RGB)]
    edges = ReviewApp.graph_edges(SimpleNamespace(truth=SimpleNamespace(value=True)), step)
    assert edges == [(3, 2, AGREED_RGB), (2, 1, MISSED_RGB), (4, 1, SPURIOUS_RGB)]


def test_an_arrow_points_from_the_upper_object_to_the_lower() -> None:
    from console.scene_draw import arrow_segments

    p, q = np.array([0.4, 0.0, 0.05]), np.array([0.5, 0.0, 0.02])
    segs = arrow_segments(p, q, lift=0.02, head=0.01)
    assert segs.shape == (3, 2, 3)
    assert np.allclose(segs[0, 0], p + [0, 0, 0.02])
    u = (q - p) / np.linalg.norm(q - p)
    assert np.allclose(segs[0, 1], q + [0, 0, 0.02] - 0.008 * u)  # short of the sphere
    # the head's strokes leave the tip backwards, mirror images across the shaft
    back = segs[1:, 1] - segs[0, 1]
    assert np.all(back @ u < 0) and np.isclose(back[0, 1], -back[1, 1])


def _viser_file(path: Path) -> dict:
    """The metadata of a .viser file (viser's format: 8-byte size, zstd of an 8-byte
    msgpack length, the msgpack, then binary buffers)."""
    import msgspec
    import zstandard

    raw = path.read_bytes()
    inner = zstandard.ZstdDecompressor().decompress(raw[8:], max_output_size=int.from_bytes(
        raw[:8], "little"))
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8:8 + n])


def test_a_session_exports_as_a_viser_recording(make_controller, tmp_path: Path) -> None:
    ctl = record_session(make_controller)
    folder = ctl.recorder.folder
    before = _digest(folder)
    out = tmp_path / "session.viser"
    assert main(["console", "--session", str(folder), "--export-viser", str(out)]) in (0, None)
    meta = _viser_file(out)
    assert meta["durationSeconds"] == pytest.approx(4 * 3.0)  # four steps, 3 s each
    times = [t for t, _ in meta["messages"]]
    assert times == sorted(times) and times[-1] == pytest.approx(9.0)
    names = [m.get("name", "") for _, m in meta["messages"]]
    clouds = [t for t, m in meta["messages"]
              if m.get("name") == "/cloud" and m.get("type") == "PointCloudMessage"]
    assert clouds == [0.0, 3.0, 6.0, 9.0], {m.get("type") for _, m in meta["messages"]}
    assert "/title" in names and any(n.startswith("/marks/") for n in names)
    assert not any(n.startswith("/robot") for n in names)
    assert _digest(folder) == before  # the recording is only read


def test_export_viser_needs_a_recording(capsys) -> None:
    assert main(["console", "--export-viser", "x.viser"]) == 2
    assert "--export-viser FILE needs a recording" in capsys.readouterr().err


def test_a_browser_across_sessions_filters_files_verdicts_and_exports(make_controller,
                                                                     tmp_path: Path) -> None:
    from console.recording import open_sessions
    from console.review import ReviewApp
    from scenes.freegraspdata import FreeGraspDataset

    first = record_session(make_controller).recorder.folder
    second = record_session(make_controller).recorder.folder
    root = first.parent
    assert second.parent == root
    rec = open_sessions(root)
    assert rec.kind == "sessions" and len(rec.steps) == 8
    assert rec.steps[0].key == f"{first.name}/step0000"
    assert rec.steps[4].title().startswith(f"{second.name} #0 ")
    assert rec.counts()["S"] == 2  # the operator's annotation in each session
    app = ReviewApp(rec, port=0)
    try:
        app.filter.value = next(o for o in app.filter.options if o.startswith("S ("))
        assert [s.key for s in app.visible()] == [f"{first.name}/step0001",
                                                  f"{second.name}/step0001"]
        # a verdict goes to the step's own session, under its own key
        app.kinds["S"].value, app.kinds["other"].value = True, True
        app._on_save(SimpleNamespace(client=SimpleNamespace(client_id=3)))
        assert ReviewNotes.load(first).notes["step0001"]["failures"] == ["S", "other"]
        assert not (root / REVIEW_FILE).exists()
        assert "other (1)" in app.filter.options
        # export what the filter shows
        out, report = app.export_selection()
        assert out.parent == root / "exports" and len(report.rows) == 2
        assert [r.annotation for r in FreeGraspDataset(out)] == ["the sponge", "the sponge"]
        app.filter.value = next(o for o in app.filter.options if o.startswith("M ("))
        app._on_export()
        assert "Nothing exported" in app.exported.content
    finally:
        app.close()
    with pytest.raises(DatasetError, match="holds no console session"):
        open_sessions(tmp_path / "empty" if (tmp_path / "empty").mkdir() is None else tmp_path)


def test_sessions_flag_errors_are_clear(tmp_path: Path, capsys) -> None:
    assert main(["console", "--sessions", str(tmp_path / "none"), "--port", "0"]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert main(["console", "--sessions", str(tmp_path), "--episode", "x.json"]) == 2
    assert "give one recording to review" in capsys.readouterr().err


def test_the_belief_picture_draws_the_chain_over_the_marks() -> None:
    from console.recording import Beliefs, belief_picture
    from pipeline.records import Mark
    from scenes.ground_truth import OcclusionGraph
    from scenes.show import FIRST_PICK_BGR, TARGET_BGR, layout

    marks = [Mark(1, (50.0, 20.0), "book"), Mark(2, (120.0, 40.0), "cup"),
             Mark(3, (200.0, 60.0), "spoon"), Mark(4, (10.0, 90.0), "")]
    b = Beliefs(((1, 2), (2, 3)), (1, 2, 3), 3)
    pic = belief_picture(b, marks, 360, 240)
    assert pic.shape == (240, 360, 3) and pic.dtype == np.uint8
    pos = layout(OcclusionGraph.from_edges([1, 2, 3, 4], [(1, 2), (2, 3)]),
                 {m.id: m.uv[0] for m in marks}, 360, 240)
    assert pos[1][1] < pos[2][1] < pos[3][1]  # the pile's layers, top first
    x, y = pos[3]  # inside each node's disc, above its number
    assert tuple(pic[y - 10, x]) == tuple(TARGET_BGR[::-1])  # RGB of the gold target
    x, y = pos[1]
    assert tuple(pic[y - 10, x]) == tuple(FIRST_PICK_BGR[::-1])  # the pick
    assert belief_picture(None, marks) is None


def test_learned_beliefs_carry_each_edge_probability_to_the_arrows_and_the_picture() -> None:
    import json

    from console.recording import belief_picture, beliefs
    from console.scene_draw import BELIEVED_RGB, CHAIN_RGB, FADED_RGB, graph_arrows
    from pipeline.records import Mark

    raw = json.dumps({"occlusion": [[1, 2, 10.0, 0.02, 0.9], [2, 3, 4.0, 0.01, 0.25]],
                      "plan": {"target": 3, "chain": [2, 3]}})
    b = beliefs({"decision": {"raw": raw}})
    assert b is not None and b.probability == {(1, 2): 0.9, (2, 3): 0.25}
    arrows = dict(((a, c), rgb) for a, c, rgb in graph_arrows(set(b.edges), b.chain_edges, None,
                                                             b.probability))
    # a sure edge keeps (almost all of) its colour, a doubtful one fades towards FADED_RGB
    for edge, p, rgb in (((1, 2), 0.9, BELIEVED_RGB), ((2, 3), 0.25, CHAIN_RGB)):
        want = p * np.array(rgb) + (1 - p) * np.array(FADED_RGB)
        assert np.abs(np.array(arrows[edge]) - want).max() <= 0.5, edge
    rules = beliefs({"decision": {"raw": json.dumps({"occlusion": [[1, 2, 10.0, 0.02]],
                                                     "plan": {}})}})
    assert rules is not None and rules.probability == {}
    assert graph_arrows({(1, 2)}, set(), None, rules.probability) == [(1, 2, BELIEVED_RGB)]
    marks = [Mark(1, (50.0, 20.0), "book"), Mark(2, (120.0, 40.0), "cup"),
             Mark(3, (200.0, 60.0), "spoon")]
    with_p, without = belief_picture(b, marks), belief_picture(
        beliefs({"decision": {"raw": raw.replace(", 0.9]", "]").replace(", 0.25]", "]")}}), marks)
    assert with_p is not None and without is not None
    assert (with_p != without).any()  # the probabilities are written on the arrows
