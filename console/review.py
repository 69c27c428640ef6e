"""Read-only review of a recording in the browser: ``freegrasp console --episode FILE``
(an evaluation's episode) or ``--session DIR`` (an earlier console session).

The page lists the recording's steps (filtered by failure kind, with counts), and for the
selected one shows what the reasoner saw (the marked image, the chosen mask on it), its
decision, rationale, the recognizer's reading of every mark, the model calls, the grasps
and the outcome; in 3D, the step's point cloud with its marks and grasp candidates as
they were (recordings with depth and camera), and what the reasoner believed: its
estimated occlusion graph as arrows between the marks, the chain to the target
highlighted, and, where the recording holds the simulator's truth, the true graph beside
it with the differences marked (missed, not there). There is no robot, no simulation and no
control that could act: the reviewer files a verdict per step (failure kinds, a note),
saved to ``review.jsonl`` beside the recording (:class:`console.recording.ReviewNotes`),
which the recording itself never changes.
"""

from __future__ import annotations

import logging
import threading
from pathlib import Path
from typing import Any

import numpy as np

from console.access import AccessPolicy, guarded_viser_server, page_url
from console.app import CAMERA_LOOK_AT, CAMERA_POSITION, free_port
from console.history import draw_recorded_step, with_mask
from console.recording import (
    FILTERS,
    RecordedStep,
    Recording,
    SessionsNotes,
    belief_picture,
    beliefs,
    load_notes,
    step_markdown,
    step_source,
    true_mark_edges,
)
from console.scene_draw import SceneDrawer, graph_arrows
from console.state import FAILURE_KINDS
from scenes.errors import DatasetError

log = logging.getLogger("freegrasp.review")

NO_STEP = "(no step)"
REVIEW_STRIDE = 3
"""Every how many pixels a recorded step's cloud takes a point (a third of the console's
points: a review shows many steps, often in a browser without a GPU)."""


class ReviewApp:
    """The review page of ``recording``; ``port=0`` picks a free port."""

    def __init__(self, recording: Recording, host: str = "127.0.0.1", port: int = 8080,
                 policy: AccessPolicy | None = None) -> None:
        self.rec = recording
        self.notes = load_notes(recording)
        if port == 0:
            port = free_port(host)
        self.policy = policy or AccessPolicy.for_bind(host)
        self.server = guarded_viser_server(host, port, self.policy)
        self.host, self.port = host, self.server.get_port()
        self.server.gui.configure_theme(control_width="large", show_share_button=False,
                                        dark_mode=False)
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0)
        self.draw = SceneDrawer(self.server, stride=REVIEW_STRIDE)
        self._lock = threading.RLock()
        self.shown: RecordedStep | None = None
        self._obs: Any = None  # the shown step's observation (decoded once per step)
        gui = self.server.gui
        meta = recording.meta
        ending = meta.get("stop_reason")
        gui.add_markdown(f"**Review (read-only)**: {recording.title}  \n*{recording.folder}*"
                         + (f"  \n*Ended:* {ending}" if ending else ""), order=0)
        with gui.add_folder("Steps", order=1):
            self.filter = gui.add_dropdown("Show", self._filter_options(), hint=(
                "steps of one failure kind (the reviewer's verdict, else the operator's "
                "annotation, else the step's own S / P / M attribution)"))
            self.step = gui.add_dropdown("Step", (NO_STEP,))
            self.prev = gui.add_button("Previous step")
            self.next = gui.add_button("Next step")
        with gui.add_folder("Step", order=2):
            self.image = gui.add_image(np.zeros((48, 64, 3), np.uint8),
                                       label="what the reasoner saw")
            self.graph_image = gui.add_image(np.zeros((8, 8, 3), np.uint8), visible=False,
                                             label="the occlusion graph it estimated")
            self.truth = gui.add_checkbox("Show the simulator's graph", False, hint=(
                "3D arrows: the estimated occlusion graph (orange, the chain to the target "
                "red); ticked, beside the true one: green agreed, red missed, grey not there"))
            self.text = gui.add_markdown("*No step.*")
        with gui.add_folder("Export", order=4, expand_by_default=False):
            self.export = gui.add_button("Export these steps", disabled=recording.kind == "episode",
                                         hint="the steps under the filter with a known answer, as "
                                         "a FreeGraspData folder (rows, npz_file/ masks) under "
                                         "exports/ beside the recording")
            self.exported = gui.add_markdown("")
        with gui.add_folder("Verdict", order=3):
            self.kinds = {k: gui.add_checkbox(k, False) for k in FAILURE_KINDS}
            self.note = gui.add_text("Note", "", hint="what went wrong, what was right")
            self.save = gui.add_button("Save verdict", color="green")
            self.saved = gui.add_markdown("")
        self.filter.on_update(self._safe(lambda _e: self._refill()))
        self.step.on_update(self._safe(lambda _e: self.show(self._selected())))
        self.prev.on_click(self._safe(lambda _e: self._move(-1)))
        self.next.on_click(self._safe(lambda _e: self._move(+1)))
        self.save.on_click(self._safe(self._on_save))
        self.export.on_click(self._safe(lambda _e: self._on_export()))
        self.truth.on_update(self._safe(lambda _e: self._draw_graph()))
        self._refill()

    @property
    def url(self) -> str:
        """The page's address, with the access token when the console needs one."""
        return page_url(self.host, self.port, self.policy)

    # ------------------------------------------------------------------ steps

    def _filter_options(self) -> tuple[str, ...]:
        counts = self.rec.counts(self.notes.verdicts())
        return tuple(f"{k} ({counts[k]})" for k in FILTERS)

    def _filter(self) -> str:
        return self.filter.value.rsplit(" (", 1)[0]

    def visible(self) -> list[RecordedStep]:
        """The steps the current filter shows."""
        return self.rec.filtered(self._filter(), self.notes.verdicts())

    def _refill(self) -> None:
        with self._lock:
            steps = self.visible()
            options = tuple(s.title() for s in steps) or (NO_STEP,)
            keep = self.shown.title() if self.shown is not None else None
            self.step.options = options
            self.step.value = keep if keep in options else options[0]
            self.show(self._selected())

    def _selected(self) -> RecordedStep | None:
        for s in self.visible():
            if s.title() == self.step.value:
                return s
        return None

    def _move(self, delta: int) -> None:
        steps = self.visible()
        if not steps:
            return
        titles = [s.title() for s in steps]
        k = titles.index(self.step.value) if self.step.value in titles else 0
        self.step.value = titles[int(np.clip(k + delta, 0, len(titles) - 1))]

    def show(self, step: RecordedStep | None) -> None:
        """Show ``step`` (None: nothing) in the panels and in 3D."""
        with self._lock:
            if step is not None and step is self.shown:
                return  # already on the page (a dropdown set from here calls back)
            self.shown = step
            if step is None:
                self.image.image = np.zeros((48, 64, 3), np.uint8)
                self.text.content = "*No step under this filter.*"
                self.draw.draw_observation(None)
                self.draw.clear_proposal()
                return
            marked = step.image("marked")
            mask = step.mask()
            if marked is not None:
                self.image.image = with_mask(marked, mask)
            pic = belief_picture(beliefs(step.record), step.marks())
            if pic is not None:
                self.graph_image.image = pic
            self.graph_image.visible = pic is not None
            verdict = self.notes.notes.get(step.key)
            self.text.content = step_markdown(step, verdict)
            for k, box in self.kinds.items():
                box.value = k in (verdict["failures"] if verdict else step.failures)
            self.note.value = verdict["note"] if verdict else ""
            self.saved.content = ""
            self._obs = draw_recorded_step(self.draw, step)
            self.truth.disabled = true_mark_edges(step.truth) is None
            self._draw_graph()

    def graph_edges(self, step: RecordedStep) -> list[tuple[int, int, tuple[int, int, int]]]:
        """The arrows to draw for ``step``: its believed graph (the chain highlighted), or,
        with the simulator's graph shown, agreed / missed / not-there edges."""
        b = beliefs(step.record)
        return graph_arrows(set(b.edges) if b else set(), b.chain_edges if b else set(),
                            true_mark_edges(step.truth) if self.truth.value else None)

    def _draw_graph(self) -> None:
        """The shown step's occlusion arrows, on its observation as decoded by :meth:`show`."""
        with self._lock:
            step = self.shown
            if step is None:
                self.draw.draw_graph(None, (), ())
                return
            self.draw.draw_graph(self._obs, step.marks(), self.graph_edges(step))

    # ------------------------------------------------------------------ verdicts

    def _on_save(self, event: Any) -> None:
        step = self.shown
        if step is None:
            self.saved.content = "*No step to file a verdict on.*"
            return
        by = f"tab {getattr(getattr(event, 'client', None), 'client_id', '?')}"
        d = self.notes.save(step.key, [k for k, box in self.kinds.items() if box.value],
                            self.note.value.strip(), by)
        where = self.notes.file_of(step.key) if isinstance(self.notes, SessionsNotes) \
            else self.rec.folder / "review.jsonl"
        self.saved.content = (f"Saved to {where}: "
                              f"{', '.join(d['failures']) or 'no failure'}")
        self.filter.options = self._filter_options()
        self.filter.value = next(o for o in self.filter.options
                                 if o.rsplit(" (", 1)[0] == self._filter())
        self.text.content = step_markdown(step, d)

    def export_selection(self) -> tuple[Path, Any]:
        """Write the shown filter's session steps that have a known answer as a FreeGraspData
        folder ``exports/<filter>-<time>/`` beside the recording; (folder, report)."""
        import datetime as dt

        from console.annotations import export_folder

        pairs = [src for s in self.visible() if (src := step_source(self.rec, s)) is not None]
        if not pairs:
            raise DatasetError("no console-session step under this filter to export")
        wanted = {(folder.resolve(), sid) for folder, sid in pairs}
        sessions = sorted({folder for folder, _ in pairs})
        stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        name = "".join(c if c.isalnum() else "_" for c in self._filter())
        out = self.rec.folder / "exports" / f"{name}-{stamp}"
        report = export_folder(sessions, out, lambda session, line: (
            Path(session).resolve(), int(line["id"])) in wanted)
        return out, report

    def _on_export(self) -> None:
        try:
            out, r = self.export_selection()
        except DatasetError as err:
            self.exported.content = f"*Nothing exported:* {err}"
            return
        self.exported.content = (f"Wrote {len(r.rows)} rows to `{out}` ({len(r.skipped)} "
                                 "steps without a known answer skipped).")

    def _safe(self, fn: Any) -> Any:
        def run(*args: Any) -> None:
            try:
                fn(*args)
            except Exception as err:
                log.exception("review handler failed")
                for client in list(self.server.get_clients().values()):
                    client.add_notification("Review error", f"{type(err).__name__}: {err}",
                                            color="red")
        return run

    def serve_forever(self) -> None:
        try:
            self.server.sleep_forever()
        finally:
            self.close()

    def close(self) -> None:
        self.server.stop()
