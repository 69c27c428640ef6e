"""Property-based fuzz of recordings, FreeGrasp's third untrusted input (hypothesis; the
``dev`` extra): a console session folder or an evaluation episode someone copied around.

Each input is a recording built from a real one (:func:`sample_recordings`: a session and
an episode written by :class:`console.session.SessionRecorder` and
:class:`pipeline.storage.EpisodeWriter`) with its index damaged: ``steps.jsonl`` lines
replaced by any JSON value, by bytes that are not UTF-8, or by a real line with one field
changed; file names swapped for hostile ones (``../secret.png``, the secret's absolute
path, a symlink to it, a folder, a file of another kind or size); arbitrary
``actions.jsonl``, ``review.jsonl`` and ``model_calls.jsonl`` lines. A planted
``secret.png`` beside the recording is a valid PNG of the recorded size, so only the
folder check keeps it out.

The property: opening it for review (every step's text, images, mask and point cloud),
reading its verdicts, exporting it as FreeGraspData rows and replaying its model calls
give a result or a typed :class:`~scenes.errors.FreeGraspError`, never a traceback, and no
step, row or image comes from outside the folder.

``make test`` runs a few hundred inputs (``tests/console/test_recordings_untrusted.py``);
``freegrasp bench fuzz --targets recordings`` runs 10 000 or more.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from scenes.errors import FreeGraspError

SECRET = "secret.png"
"""The file planted beside each fuzzed recording: what no output may contain."""

SIZE = (160, 120)
"""[px] The sample recordings' image size (small: the fuzz writes thousands)."""


def sample_recordings(root: Path, seed: int = 5) -> tuple[Path, Path]:
    """A two-step console session and a one-step evaluation episode in ``root``
    (``session/``, ``episode/``), written by the real recorders from a generated scene
    seen at :data:`SIZE`, with truth, a mask, a grasp, beliefs and a model call."""
    from console.session import SessionRecorder
    from pipeline.marks import draw_marks
    from pipeline.records import (
        Decision,
        EpisodeRecord,
        GraspCandidate,
        Mark,
        Mask,
        Outcome,
        StageTimes,
        StepRecord,
    )
    from pipeline.step import Proposal
    from pipeline.storage import EpisodeWriter
    from pipeline.vlm.record import ModelCall, ModelRequest
    from scenes.camera import Intrinsics
    from scenes.generate import generate_scene
    from scenes.views import Observation, default_camera, observe

    scene = generate_scene(seed, n_objects=4)
    w, h = SIZE
    camera = default_camera(scene.workcell, Intrinsics(w, h, 0.866 * w, 0.866 * w, w / 2, h / 2))
    obs = Observation.from_view(observe(scene, camera))
    assert obs.truth is not None
    marks = []
    for inst in obs.truth.object_ids.tolist():
        vs, us = np.nonzero(obs.truth.instances == inst)
        if len(us):
            marks.append(Mark(len(marks) + 1, (float(us.mean()), float(vs.mean()))))
    first = int(obs.truth.object_ids[0])
    raw = json.dumps({"occlusion": [[1, 2]], "plan": {"chain": [1], "target": 1}})
    decision = Decision(1, scene.class_names[first], True, "the only one", raw=raw,
                        target_id=1)
    mask = Mask(obs.truth.instances == first, 1)
    grasp = GraspCandidate(np.eye(4), np.eye(4), 0.05, 0.02, 0.9)
    call = ModelCall(ModelRequest("gpt-4o", "http://127.0.0.1:1/v1", None, "Grasp the mug"),
                     text='{"mark_id": 1}', latency_s=0.5)
    proposal = Proposal(obs, "the mug", tuple(marks), draw_marks(obs.rgb, marks), {},
                        decision, mask, (grasp,), StageTimes())
    records = [StepRecord(k, "the mug", tuple(marks), decision, mask, (grasp,), 0,
                          Outcome(True, first, True), StageTimes(), operator="approved",
                          model_calls=(call.to_json(),)) for k in range(2)]
    session = SessionRecorder(root / "session", {"seed": seed})
    for rec in records:
        sid = session.add_step(proposal, rec, {"episode": 0, "scene": {
            "kind": "generated", "seed": seed, "scene_id": seed}})
        session.update_step(sid, status="executed")
    episode = EpisodeWriter(root / "episode", {"instruction": "the mug", "row": 0})
    episode.write_step(records[0], proposal)
    episode.finish(EpisodeRecord("the mug", (records[0],), True, "target placed"))
    from pipeline.vlm.replay import CALLS_FILE

    (root / "session" / CALLS_FILE).write_text(json.dumps(call.to_json()) + "\n")
    return root / "session", root / "episode"


# ----------------------------------------------------------------------------- inputs


def hostile_names(folder: Path) -> list[str]:
    """File names a tampered index may give: outside the folder (relative, absolute,
    through a symlink), not a file, not a PNG, a PNG of another kind."""
    return ["../" + SECRET, "sub/../../" + SECRET, str(folder.parent / SECRET), "link.png",
            "linkdir/x.png", "sub", ".", "..", "", "steps.jsonl", "step0000_depth.png",
            "step0000_mask.png", "step0000_rgb.png", "missing.png", "a\x00b.png",
            "C:\\secret.png", "//" + SECRET]


def recording_strategy(session_lines: list[dict[str, Any]],
                       episode_doc: dict[str, Any], folder_hint: Path) -> Any:
    """Inputs for :func:`check_recording`: ``{"kind", "index", "extra"}``, ``index`` the
    damaged ``steps.jsonl`` (bytes) or ``episode.json`` (bytes), ``extra`` the other
    files' bytes."""
    from pipeline.tools.fuzz import damaged_documents, hypothesis_module, json_values

    st = hypothesis_module().strategies
    names = st.sampled_from(hostile_names(folder_hint))

    @st.composite
    def renamed(draw: Any, doc: dict[str, Any]) -> dict[str, Any]:
        out = json.loads(json.dumps(doc))
        files = out.get("files") or {}
        for role in draw(st.lists(st.sampled_from(sorted(files) or ["rgb"]), max_size=3)):
            files[role] = draw(names | json_values(3))
        out["files"] = files
        return out

    def line_of(doc: dict[str, Any]) -> Any:
        as_bytes = st.builds(lambda d: json.dumps(d).encode(), damaged_documents(doc)
                             | renamed(doc) | renamed(doc) | st.just(doc))
        return as_bytes | st.builds(lambda v: json.dumps(v).encode(), json_values()) \
            | st.binary(max_size=40) | st.just(b"\xff\xfe{\"id\": 0}")

    session_index = st.lists(st.sampled_from(session_lines).flatmap(line_of), max_size=4) \
        .map(b"\n".join)
    episode_index = st.builds(lambda d: json.dumps(d).encode(),
                              damaged_documents(episode_doc) | st.just(episode_doc)
                              | st.builds(lambda steps: {**episode_doc, "steps": steps},
                                          st.lists(st.sampled_from(episode_doc["steps"])
                                                   .flatmap(renamed), max_size=2))) \
        | st.binary(max_size=60)
    any_lines = st.lists(st.builds(lambda v: json.dumps(v).encode(), json_values())
                         | st.binary(max_size=30), max_size=3).map(b"\n".join)
    extra = st.fixed_dictionaries({"actions.jsonl": any_lines, "review.jsonl": any_lines,
                                   "model_calls.jsonl": any_lines | st.just(b"")})
    return st.one_of(
        st.fixed_dictionaries({"kind": st.just("session"), "index": session_index,
                               "extra": extra}),
        st.fixed_dictionaries({"kind": st.just("episode"), "index": episode_index,
                               "extra": extra}))


# ----------------------------------------------------------------------------- the check


class RecordingFuzz:
    """The sample recordings, a work folder with the planted secret, and the check."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)
        self.session, self.episode = sample_recordings(self.root / "sample")
        self.work = self.root / "work"
        self.work.mkdir()
        from scenes.metagraspnet import decode_png, encode_png

        rgb = decode_png((self.session / "step0000_rgb.png").read_bytes(), "sample")
        (self.work / SECRET).write_bytes(encode_png(255 - rgb))  # a PNG of the right size
        os.chmod(self.work / SECRET, 0o600)
        self.secret_bytes = (self.work / SECRET).read_bytes()
        from console.session import read_steps

        self.session_lines = read_steps(self.session)
        self.episode_doc = json.loads((self.episode / "episode.json").read_text())
        self.n = 0

    def strategy(self) -> Any:
        return recording_strategy(self.session_lines, self.episode_doc, self.work / "rec")

    def _folder(self, value: dict[str, Any]) -> Path:
        self.n += 1
        folder = self.work / f"rec{self.n}"
        source = self.session if value["kind"] == "session" else self.episode
        folder.mkdir()
        for f in source.iterdir():
            if f.suffix == ".png":
                os.link(f, folder / f.name)  # hard links: regular files inside the folder
        (folder / "sub").mkdir()
        (folder / "link.png").symlink_to(self.work / SECRET)
        (folder / "linkdir").symlink_to(self.work)
        index = "steps.jsonl" if value["kind"] == "session" else "episode.json"
        (folder / index).write_bytes(value["index"])
        for name, data in value["extra"].items():
            (folder / name).write_bytes(data)
        return folder

    def check(self, value: dict[str, Any]) -> str:
        folder = self._folder(value)
        try:
            return self._read_all(folder)
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def _read_all(self, folder: Path) -> str:
        from console.annotations import export_folder, session_rows
        from console.recording import (
            ReviewNotes,
            belief_picture,
            beliefs,
            open_recording,
            step_markdown,
        )
        from pipeline.vlm.replay import CallStore

        outcomes = []
        real = Path(os.path.realpath(folder))
        try:
            rec = open_recording(folder)
            for step in rec.steps:
                for path in step.files.values():
                    if not Path(os.path.realpath(path)).is_relative_to(real):
                        raise AssertionError(f"{step.key} names {path}, outside {folder}")
                for role in ("rgb", "marked"):
                    img = step.image(role)
                    if img is not None and img.shape[1::-1] != SIZE:
                        raise AssertionError(f"{step.key}'s {role} is {img.shape}")
                step.mask()
                step.observation()
                step_markdown(step)
                belief_picture(beliefs(step.record), step.marks())
            outcomes.append("opened")
        except FreeGraspError as err:
            outcomes.append(type(err).__name__)
        ReviewNotes.load(folder)
        try:
            CallStore(folder)
        except FreeGraspError as err:
            outcomes.append(type(err).__name__)
        if (folder / "steps.jsonl").exists():
            try:
                report = session_rows(folder)
                for row in report.rows:
                    if row.image_png == self.secret_bytes:
                        raise AssertionError("an exported row's image is the secret")
                if report.rows:
                    export_folder([folder], folder.parent / f"{folder.name}-export")
                    shutil.rmtree(folder.parent / f"{folder.name}-export")
                outcomes.append(f"{len(report.rows)} rows")
            except FreeGraspError as err:
                outcomes.append(type(err).__name__)
        return " / ".join(outcomes)


def fuzz_recordings(examples: int = 300, seed: int = 0) -> Any:
    """Fuzz the recording readers, the export and the replay (see the module doc)."""
    from pipeline.tools.fuzz import run_fuzz

    with tempfile.TemporaryDirectory(prefix="freegrasp-fuzz-") as tmp:
        fuzz = RecordingFuzz(Path(tmp))
        return run_fuzz("recordings", fuzz.strategy(), fuzz.check, examples, seed)
