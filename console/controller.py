"""The console's state and actions, without a browser: one robot, one action at a time.

``Controller`` holds the simulated world, the pipeline, the current proposal and the
session recorder. Every action that takes time (a step, an execution, a new scene) runs in
one worker thread; a second action while one runs is refused with a notification (so a
double click never executes twice) — except the emergency stop, which is never refused.
Errors never escape an action: a :class:`scenes.errors.FreeGraspError` (bad instruction,
no grasp, unreachable pose, backend failure) becomes a warning notification with its
message, anything else an error notification; both are logged.

Views (the viser app, or a test's recorder) implement :class:`ConsoleView` and are told
what changed; they read :attr:`Controller.state`, a frozen snapshot.

One step: ``run_step`` (propose on the current observation) -> ``approve`` (or
``override_mark`` / ``select_grasp`` / ``run_step`` again with an edited instruction) ->
``execute``. ``run_to_target`` does the same, and after each approval executes and
proposes the next step until the target is in the blue bin, a failure, an emergency stop
or the step limit.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from console.access import DataRoots
from console.state import (
    FAILURE_KINDS,
    Annotation,
    ConsoleError,
    ConsoleState,
    ConsoleView,
    ImageScenario,
    SceneSource,
)
from console.worlds import SimWorlds, WorldFactory
from pipeline.backends import BackendChoice
from pipeline.episode import attribute, expected_instance, remember_target, step_record
from pipeline.records import Outcome, StepRecord
from pipeline.stages import ReasonContext
from pipeline.step import Pipeline, Proposal
from scenes.errors import FreeGraspError
from scenes.views import Observation

__all__ = ["FAILURE_KINDS", "MAX_STEPS", "Annotation", "ConsoleError", "ConsoleState",
           "ConsoleView", "Controller", "ImageScenario", "SceneSource"]

log = logging.getLogger("freegrasp.console")

MAX_STEPS = 8
"""Step limit of ``run_to_target``."""
CLOSE_WARM_UP_WAIT = 2.0
"""How long :meth:`Controller.close` waits for a backend warm-up still running [s]."""


@dataclass
class _Episode:
    number: int
    instruction: str = ""
    k: int = 0
    context: ReasonContext = field(default_factory=ReasonContext)
    records: list[StepRecord] = field(default_factory=list)
    done: bool = False


# ----------------------------------------------------------------------------- controller


class Controller:
    """The console's model and actions (see the module docstring).

    Args:
        choice: backend names per stage (built at :meth:`start`).
        recorder: the session recorder (None: nothing is saved).
        speed: playback of executions relative to simulated time (1.0 = real time; 0 = as
            fast as the simulation runs).
        stream_hz: the most joint states per wall-clock second passed to views [Hz].
        world_kw: keyword arguments for :class:`robots.world.SimWorld` (e.g. ``settle``).
        pipeline: use this pipeline instead of building ``choice`` (tests, custom stages).
        worlds: how worlds are made (default :class:`SimWorlds`: PyBullet simulation).
        data_roots: the folders :meth:`open_dataset` may open datasets from (default: the
            working directory); the dataset given to :meth:`start` is always allowed.
    """

    def __init__(self, choice: BackendChoice | None = None, recorder: Any = None,
                 speed: float = 1.0, stream_hz: float = 60.0,
                 world_kw: dict[str, Any] | None = None, pipeline: Pipeline | None = None,
                 worlds: WorldFactory | None = None,
                 data_roots: DataRoots | None = None) -> None:
        self.choice = choice or BackendChoice()
        self.data_roots = data_roots or DataRoots.of([Path.cwd()])
        self._given_pipeline = pipeline
        self.pipeline: Pipeline | None = None
        self.worlds: WorldFactory = worlds or SimWorlds()
        self.recorder = recorder
        self.speed = float(speed)
        self.stream_hz = float(stream_hz)
        self.world_kw = dict(world_kw or {})
        self.world: Any = None  # robots.world.SimWorld
        self.source: SceneSource | None = None
        self.obs: Observation | None = None
        self.image_only: ImageScenario | None = None
        self.dataset: Any = None  # scenes.freegraspdata.FreeGraspDataset
        self.proposal: Proposal | None = None
        self.grasp_index = 0
        self.approved = False
        self.executed = False
        self.operator = "pending"
        self.auto = False
        self.step_id: int | None = None
        self.last_outcome: Outcome | None = None
        self.last_record: StepRecord | None = None
        self.last_pick: Any = None
        self.target: int | None = None
        self.instruction_hint: str | None = None
        self.episode = _Episode(0)
        self._episodes = 0
        self.busy: str | None = None
        self.views: list[ConsoleView] = []
        self.timeline: deque[tuple[str, float]] = deque(maxlen=10_000)
        self._job_lock = threading.Lock()
        self._state_lock = threading.RLock()
        self._stop = threading.Event()
        self._worker: threading.Thread | None = None
        self._warm_thread: threading.Thread | None = None
        self._obs_ready = threading.Event()
        self._imports_done = threading.Event()
        self._closed = threading.Event()
        self._last_stream = 0.0
        self._last_progress = 0.0
        self._pace: tuple[float, float] | None = None
        self._q_start: np.ndarray | None = None
        self._objects_out: dict[int, np.ndarray] = {}

    # ------------------------------------------------------------------ views

    def add_view(self, view: ConsoleView) -> None:
        self.views.append(view)

    @property
    def state(self) -> ConsoleState:
        with self._state_lock:
            steps = tuple(self.recorder.summaries()) if self.recorder is not None else ()
            return ConsoleState(
                busy=self.busy, source=self.source, obs=self.obs, proposal=self.proposal,
                grasp_index=self.grasp_index, approved=self.approved, executed=self.executed,
                operator=self.operator, auto=self.auto, instruction=self.episode.instruction,
                instruction_hint=self.instruction_hint, episode=self.episode.number,
                episode_step=self.episode.k, step_id=self.step_id,
                last_outcome=self.last_outcome, last_record=self.last_record,
                target=self.target, choice=self.choice,
                backends=self.pipeline.backends if self.pipeline else {},
                dataset_root=self.dataset.root if self.dataset is not None else None,
                dataset_rows=len(self.dataset) if self.dataset is not None else 0,
                image_only=self.image_only,
                session=self.recorder.folder if self.recorder is not None else None,
                session_steps=steps, speed=self.speed, objects_out=dict(self._objects_out))

    def _changed(self, *what: str) -> None:
        self.timeline.append(("changed:" + ",".join(what), time.perf_counter()))
        state = self.state
        for v in self.views:
            _safe(v.update, state, frozenset(what))

    def _notify(self, level: str, title: str, body: str) -> None:
        getattr(log, {"error": "error", "warning": "warning"}.get(level, "info"))(
            "%s: %s", title, body)
        for v in self.views:
            _safe(v.notify, level, title, body)

    def _progress(self, text: str | None) -> None:
        for v in self.views:
            _safe(v.progress, text)

    # ------------------------------------------------------------------ jobs

    def _submit(self, label: str, fn: Callable[..., None], *args: Any) -> bool:
        """Run ``fn(*args)`` in the worker thread; False (and a notification) if busy."""
        if not self._job_lock.acquire(blocking=False):
            self._notify("warning", "Busy", f"'{self.busy}' is still running; wait for it "
                         "(or press Emergency stop).")
            return False
        with self._state_lock:
            self.busy = label
        self.timeline.append((f"start:{label}", time.perf_counter()))
        self._changed("busy")
        t = threading.Thread(target=self._run_job, args=(label, fn, args), daemon=True,
                             name=f"console-{label}")
        self._worker = t
        t.start()
        return True

    def _run_job(self, label: str, fn: Callable[..., None], args: tuple[Any, ...]) -> None:
        try:
            fn(*args)
        except FreeGraspError as err:
            self._notify("warning", f"{label}: not done", str(err))
        except Exception as err:
            log.exception("%s failed", label)
            self._notify("error", f"{label} failed", f"{type(err).__name__}: {err}")
        finally:
            with self._state_lock:
                self.busy = None
            self._progress(None)
            self.timeline.append((f"end:{label}", time.perf_counter()))
            self._job_lock.release()
            self._changed("busy")

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the running action ends (True) or ``timeout`` [s] passes (False)."""
        t = self._worker
        if t is not None:
            t.join(timeout)
            return not t.is_alive()
        return True

    @property
    def is_busy(self) -> bool:
        return self.busy is not None

    # ------------------------------------------------------------------ start and scenes

    def start(self, seed: int = 0, n_objects: int | None = None, dataset: Path | None = None,
              row: int | None = None) -> bool:
        """Load the first scene (generated, or ``row`` of ``dataset``) while the backends are
        built and warmed up in another thread. The action ends when the scene is shown; a
        step asked for before the backends are warm waits for them (:meth:`wait_backends`)."""
        self._warm_thread = threading.Thread(target=self._warm, daemon=True,
                                             name="console-warm-up")
        self._warm_thread.start()
        return self._submit("Start", self._do_start, seed, n_objects, dataset, row)

    def _warm(self) -> None:
        # torch first, alone: while it is half imported, scipy's array-API checks in other
        # threads (Rotation, used by drawing and planning) read sys.modules["torch"].Tensor
        # and fail. The rest of the warm-up runs beside the scene loading.
        try:
            import torch  # noqa: F401
        except ImportError:
            pass
        finally:
            self._imports_done.set()
        try:
            p = self._given_pipeline or self.choice.build()
            _warm_up(p)
            self._obs_ready.wait(120.0)
            if self.obs is not None:  # the first call of a pipeline costs extra
                try:
                    p.propose(self.obs, "the object")
                except FreeGraspError:  # e.g. a backend that needs a target: fine here
                    log.debug("warm-up step failed", exc_info=True)
            if self._closed.is_set():  # closed while warming up: nobody to tell
                return
            with self._state_lock:
                self.pipeline = p
            self.timeline.append(("backends_ready", time.perf_counter()))
            self._changed("backends")
            self._notify("info", "Backends ready", ", ".join(f"{k} {v}" for k, v in
                                                             p.backends.items()))
        except Exception as err:
            log.exception("starting the backends failed")
            self._notify("error", "Backends failed to start",
                         f"{type(err).__name__}: {err}. Choose others in the Backends panel.")

    def wait_backends(self, timeout: float | None = None) -> bool:
        """Block until the start-up warm-up of the backends ended (True) or ``timeout``."""
        t = self._warm_thread
        if t is not None and t.is_alive():
            if threading.current_thread() is not t:
                self._progress("Waiting for the backends to warm up…")
            t.join(timeout)
            return not t.is_alive()
        return True

    def _do_start(self, seed: int, n_objects: int | None, dataset: Path | None,
                  row: int | None) -> None:
        self._progress("Loading the scene…")
        self._imports_done.wait(120.0)
        try:
            if dataset is not None:
                self._do_open_dataset(dataset)
            if dataset is not None and row is not None:
                self._do_load_scenario(row)
            else:
                self._do_new_scene(seed, n_objects)
        finally:
            self._obs_ready.set()
        self.timeline.append(("scene_ready", time.perf_counter()))
        self._notify("info", "Console ready", f"{self.source.label if self.source else ''}. "
                     "Type an instruction and press Run step.")

    def new_scene(self, seed: int, n_objects: int | None = None) -> bool:
        return self._submit("New scene", self._do_new_scene, int(seed), n_objects)

    def _do_new_scene(self, seed: int, n_objects: int | None) -> None:
        self._progress(f"Generating scene {seed} (physics settling)…")
        world = self.worlds.generated(seed, n_objects, **self.world_kw)
        self._replace_world(world, SceneSource("generated", seed=seed, n_objects=n_objects),
                            target=None, hint=None)

    def reset_scene(self) -> bool:
        """Back to the loaded scene: objects where they were, arm parked."""
        return self._submit("Reset scene", self._do_reset)

    def _do_reset(self) -> None:
        w = self._require_world()
        self._progress("Resetting the scene…")
        w.reset()
        self._replace_world(w, self.source, self.target, self.instruction_hint)

    def _replace_world(self, world: Any, source: SceneSource | None, target: int | None,
                       hint: str | None) -> None:
        old = self.world
        with self._state_lock:
            self.world, self.source, self.target = world, source, target
            self.instruction_hint, self.image_only = hint, None
            self._clear_step()
            self._new_episode("")
        if old is not None and old is not world:
            _safe(old.close)
        self._observe()
        js = world.joint_state()
        for v in self.views:
            _safe(v.joint_state, js, self._objects_out)
        self._changed("scene", "proposal", "episode", "scenario")

    def _observe(self) -> None:
        w = self._require_world()
        self._progress("Observing (rendering the camera image)…")
        obs = w.observe()
        out = self._object_poses_outside()
        with self._state_lock:
            self.obs = obs
            self._objects_out = out

    def _object_poses_outside(self) -> dict[int, np.ndarray]:
        w = self.world
        if w is None:
            return {}
        return {i: w.object_pose(i) for i in w.object_ids() if not w.in_red_bin(i)}

    def object_model(self, instance: int) -> Any:
        """The catalog model (mesh, face colours) of an object of the current world."""
        w = self._require_world()
        return w.model(instance)

    # ------------------------------------------------------------------ datasets

    def open_dataset(self, root: Path | str) -> bool:
        """Open the dataset folder ``root`` (as typed in the Dataset panel): refused with a
        notification unless it lies under one of :attr:`data_roots`."""
        try:
            folder = self.data_roots.resolve(root)
        except FreeGraspError as err:
            log.warning("dataset folder refused: %s", err)
            self._notify("warning", "Dataset", str(err))
            return False
        return self._submit("Open dataset", self._do_open_dataset, folder)

    def _do_open_dataset(self, root: Path) -> None:
        from scenes.freegraspdata import FreeGraspDataset

        ds = FreeGraspDataset(Path(root).expanduser())
        with self._state_lock:
            self.dataset = ds
        self._changed("dataset")
        self._notify("info", "Dataset opened", f"{ds.root}: {len(ds)} rows, "
                     f"{len(ds.scene_ids)} scenes")

    def scenario(self, row: int) -> Any:
        if self.dataset is None:
            raise ConsoleError("open a dataset first (Dataset folder, then Open)")
        return self.dataset[int(row)]

    def scene_folder(self, row: int) -> Path | None:
        """The simulated scene folder of a row (ours), or None (a real FreeGraspData row)."""
        s = self.scenario(row)
        folder = Path(self.dataset.root) / "scenes" / f"scene{s.scene_id}"
        return folder if (folder / "scene.json").exists() else None

    def load_scenario(self, row: int) -> bool:
        return self._submit("Load scenario", self._do_load_scenario, int(row))

    def _do_load_scenario(self, row: int) -> None:
        s = self.scenario(row)
        folder = self.scene_folder(row)
        if folder is not None:
            self._progress(f"Loading scene {s.scene_id} into the simulation…")
            world = self.worlds.from_folder(folder, **self.world_kw)
            self._replace_world(world, SceneSource("dataset", dataset=self.dataset.root, row=row,
                                                   scenario=s), s.target_instance, s.annotation)
            return
        from scenes.show_dataset import graph_from_npz_occlusion

        masks = self.dataset.masks(s.scene_id)
        ids = sorted(set(np.unique(masks.instances).tolist()) - {0})
        graph = graph_from_npz_occlusion(masks.occlusion, ids) if masks.occlusion is not None \
            else None
        with self._state_lock:
            self.source = SceneSource("image", dataset=self.dataset.root, row=row, scenario=s)
            self.image_only = ImageScenario(s.image(), masks.instances, graph)
            self.target, self.instruction_hint = s.target_instance, s.annotation
            self._clear_step()
            self._new_episode("")
        self._changed("scenario", "proposal", "episode")
        self._notify("info", "Real FreeGraspData row",
                     "This row has an image but no simulated scene: its instruction and "
                     "ground truth are shown; the robot cannot execute it.")

    # ------------------------------------------------------------------ backends

    def set_backends(self, choice: BackendChoice) -> bool:
        return self._submit("Backends", self._do_set_backends, choice)

    def _do_set_backends(self, choice: BackendChoice) -> None:
        self.wait_backends()
        self._progress(f"Starting backends {choice}…")
        p = choice.build()
        _warm_up(p)
        with self._state_lock:
            self.choice, self.pipeline = choice, p
        self._changed("backends")
        self._notify("info", "Backends ready", ", ".join(f"{k} {v}" for k, v in p.backends.items()))

    # ------------------------------------------------------------------ steps

    def run_step(self, instruction: str) -> bool:
        """Propose one step for ``instruction`` on the current observation."""
        return self._submit("Run step", self._do_step, instruction, False)

    def run_to_target(self, instruction: str) -> bool:
        """Propose, wait for approval, execute, repeat until the target is placed."""
        return self._submit("Run to target", self._do_step, instruction, True)

    def _do_step(self, instruction: str, auto: bool) -> None:
        instruction = (instruction or "").strip()
        if not instruction:
            raise ConsoleError("type an instruction first, e.g. 'the red mug'")
        self._require_world()
        self._require_pipeline()
        self._supersede()
        with self._state_lock:
            if instruction != self.episode.instruction or self.episode.done:
                self._new_episode(instruction)
            self.auto = auto
        self._propose()

    def rerun(self, instruction: str) -> bool:
        """Propose the current step again with an edited instruction (same observation,
        same episode memory); the replaced proposal stays in the session as superseded."""
        return self._submit("Re-run", self._do_rerun, instruction)

    def _do_rerun(self, instruction: str) -> None:
        instruction = (instruction or "").strip()
        if not instruction:
            raise ConsoleError("type the edited instruction first")
        self._require_world()
        self._require_pipeline()
        self._supersede()
        with self._state_lock:
            if self.episode.done or not self.episode.instruction:
                self._new_episode(instruction)
            self.episode.instruction = instruction
        self._propose()

    def _propose(self) -> None:
        assert self.pipeline is not None
        if self.obs is None:
            self._observe()
        obs = self.obs
        assert obs is not None
        ep = self.episode
        self._progress(f"Step {ep.k + 1}: localize, mark, reason, segment, grasp…")
        self.timeline.append(("propose", time.perf_counter()))
        context = replace(ep.context, step=ep.k)
        if self.target is not None:
            context = replace(context, extra={**context.extra, "target_instance": self.target})
        p = self.pipeline.propose(obs, ep.instruction, context)
        self._show_proposal(p, "pending")
        d = p.decision
        if not d.ok:
            self.auto = False
            self._notify("warning", f"No object chosen ({d.status})", d.rationale)
        elif not p.grasps:
            self._notify("warning", "No grasp candidate",
                         f"no grasp on mark {d.mark_id} ({d.class_name}): choose another mark "
                         "or re-run with an edited instruction")

    def _show_proposal(self, p: Proposal, operator: str) -> None:
        rec = self._pending_record(p, operator)
        with self._state_lock:
            self.proposal, self.grasp_index = p, 0
            self.approved, self.executed, self.operator = False, False, operator
            self.last_record = rec
            if self.recorder is not None:
                self.step_id = self.recorder.add_step(p, rec, self._step_meta())
        self._changed("proposal")

    def _pending_record(self, p: Proposal, operator: str) -> StepRecord:
        return step_record(self.episode.k, p, Outcome(False, reason="awaiting the operator"), None,
                       operator, self.target, None)

    def _step_meta(self) -> dict[str, Any]:
        src = self.source
        meta: dict[str, Any] = {"episode": self.episode.number, "episode_step": self.episode.k,
                                "backends": self.pipeline.backends if self.pipeline else {},
                                "target_instance": self.target}
        if src is not None:
            meta["scene"] = {"kind": src.kind, "seed": src.seed, "n_objects": src.n_objects,
                             "scene_id": src.scene_id, "row": src.row,
                             "dataset": str(src.dataset) if src.dataset else None}
            s = src.scenario
            if s is not None:
                meta["scenario"] = {"scene_id": s.scene_id, "target": s.target,
                                    "ground_truth": list(s.ground_truth),
                                    "difficulty": s.difficulty, "ambiguous": s.ambiguous,
                                    "split": s.split, "annotation": s.annotation}
        return meta

    def _supersede(self) -> None:
        """A proposal replaced before execution is kept in the session as superseded."""
        if self.proposal is not None and not self.executed and self.recorder is not None \
                and self.step_id is not None:
            self.recorder.update_step(self.step_id, status="superseded")

    def override_mark(self, mark_id: int) -> bool:
        """Choose another mark: re-segment and re-grasp it (then approve)."""
        return self._submit("Override", self._do_override, int(mark_id))

    def _do_override(self, mark_id: int) -> None:
        p = self._require_pending()
        pipeline = self._require_pipeline()
        if mark_id not in {m.id for m in p.marks}:
            raise ConsoleError(f"no mark {mark_id}; marks: {[m.id for m in p.marks]}")
        self._supersede()
        self._progress(f"Segmenting and grasping mark {mark_id}…")
        revised = pipeline.revise(p, mark_id)
        self._show_proposal(revised, "overridden")
        if not revised.grasps:
            self._notify("warning", "No grasp candidate", f"no grasp on mark {mark_id}")

    def select_grasp(self, index: int) -> bool:
        """Choose another grasp candidate of the current proposal (0-based)."""
        if not self._job_lock.acquire(blocking=False):
            self._notify("warning", "Busy", f"'{self.busy}' is running; the grasp is kept.")
            return False
        try:
            p = self.proposal
            if p is None or self.executed:
                raise ConsoleError("no pending proposal; press Run step first")
            if not 0 <= index < len(p.grasps):
                raise ConsoleError(f"grasp {index + 1} does not exist; this proposal has "
                                   f"{len(p.grasps)} candidates")
            with self._state_lock:
                self.grasp_index = int(index)
        except ConsoleError as err:
            self._notify("warning", "Grasp not changed", str(err))
            return False
        finally:
            self._job_lock.release()
        self._changed("grasp")
        return True

    def approve(self) -> bool:
        """Accept the proposal (its selected grasp). In run-to-target mode, execute it."""
        return self._submit("Approve", self._do_approve)

    def _do_approve(self) -> None:
        p = self._require_pending()
        if self.approved:
            raise ConsoleError("already approved: press Execute")
        if not p.decision.ok:
            raise ConsoleError(f"nothing to approve: the reasoner answered "
                               f"{p.decision.status} ({p.decision.rationale}); choose a mark "
                               "(Override) or re-run with an edited instruction")
        with self._state_lock:
            self.approved = True
            if self.operator != "overridden":
                self.operator = "approved"
        if self.recorder is not None and self.step_id is not None:
            self.recorder.update_step(self.step_id, status="approved",
                                      record=replace(self.last_record, operator=self.operator)
                                      if self.last_record else None)
        self._changed("proposal")
        if self.auto:
            self._do_execute()

    def execute(self) -> bool:
        """Pick with the approved proposal's selected grasp and place in the blue bin."""
        return self._submit("Execute", self._do_execute)

    def _do_execute(self) -> None:
        p = self._require_pending()
        if not self.approved:
            raise ConsoleError("approve the proposal first (or override it)")
        w = self._require_world()
        k = self.episode.k
        if not p.grasps:
            outcome = Outcome(False, failure="P", reason="no grasp candidate on the chosen object")
            self._finish_step(p, outcome, None, None)
            return
        g = p.grasps[self.grasp_index]
        expected = expected_instance(p)
        self._stop.clear()
        self._progress(f"Step {k + 1}: executing grasp {self.grasp_index + 1} (planning)…")
        self._q_start = np.asarray(w.joint_state().q, dtype=float)
        self._pace = None
        self.timeline.append(("execute", time.perf_counter()))
        t0 = time.perf_counter()
        r = w.pick_and_place(g.T_world_tcp, g.width, expected,
                             on_joint_state=self._on_joint_state, stop=self._stop)
        exec_s = time.perf_counter() - t0
        self.last_pick = r
        outcome = Outcome(not getattr(r, "refused", False), r.held, r.placed, r.failure,
                          r.reason, r.stopped)
        p = replace(p, times=replace(p.times, execute=exec_s))
        self._finish_step(p, outcome, self.grasp_index, expected)

    def _finish_step(self, p: Proposal, outcome: Outcome, grasp: int | None,
                     expected: int | None) -> None:
        ep = self.episode
        attr = attribute(p, outcome, self.target)
        rec = step_record(ep.k, p, outcome, grasp, self.operator, self.target, attr)
        with self._state_lock:
            self.executed, self.last_outcome, self.last_record = True, outcome, rec
            ep.records.append(rec)
            ep.context = remember_target(ep.context, p, outcome)
            ep.k += 1
        if self.recorder is not None and self.step_id is not None:
            self.recorder.update_step(self.step_id, record=rec, status="executed",
                                      extra={"expected_instance": expected})
        if outcome.executed or outcome.stopped:
            self._stream(self.world.joint_state(), force=True)
            self._observe()
        self._changed("scene", "proposal", "outcome", "episode")
        self._report(rec, p)

    def _report(self, rec: StepRecord, p: Proposal) -> None:
        o, ep = rec.outcome, self.episode
        name = p.decision.class_name or "object"
        done = False
        if o.stopped:
            self._notify("warning", "Emergency stop", "The arm holds where it stopped. Press "
                         "Home arm to park it, or Reset scene.")
            done = True
        elif o.placed:
            reached = (self.target is not None and o.held == self.target) or \
                      (self.target is None and p.decision.is_target)
            fail = f" (failure {rec.failure})" if rec.failure else ""
            self._notify("info", f"Placed the {name} in the blue bin{fail}",
                         "Target reached." if reached else "Obstacle removed; next step.")
            done = reached
        else:
            why = o.reason or "see the step record"
            self._notify("warning", f"Step {rec.index + 1} failed"
                         f"{' (' + rec.failure + ')' if rec.failure else ''}", why)
            done = True
        if ep.k >= MAX_STEPS and not done:
            self._notify("warning", "Step limit", f"{MAX_STEPS} steps without reaching the target")
            done = True
        with self._state_lock:
            ep.done = done
            auto = self.auto and not done
            if not auto:
                self.auto = False
        if auto:
            self._propose()

    def _on_joint_state(self, js: Any) -> None:
        now = time.perf_counter()
        if self._q_start is not None and np.max(np.abs(np.asarray(js.q) - self._q_start)) > 1e-4:
            self.timeline.append(("first_motion", now))
            self._q_start = None
        if self.speed > 0:  # pace the animation to (a multiple of) simulated time
            if self._pace is None:
                self._pace = (now, float(js.t))
            t_wall = self._pace[0] + (float(js.t) - self._pace[1]) / self.speed
            while t_wall - now > 1e-3 and not self._stop.is_set():
                time.sleep(min(t_wall - now, 0.02))
                now = time.perf_counter()
        self._stream(js)

    def _stream(self, js: Any, force: bool = False) -> None:
        now = time.perf_counter()
        if not force and now - self._last_stream < 1.0 / self.stream_hz:
            return
        self._last_stream = now
        try:
            objects = self._object_poses_outside()
        except Exception:  # a removed body mid-motion: skip the objects this frame
            objects = {}
        self._objects_out = objects
        if getattr(js, "phase", None) and now - self._last_progress > 0.25:
            self._last_progress = now
            self._progress(f"Executing: {js.phase} (t = {js.t:.1f} s simulated)")
        for v in self.views:
            _safe(v.joint_state, js, objects)

    def stop(self) -> None:
        """Emergency stop: halts the arm at the next control tick. Never refused."""
        self._stop.set()
        with self._state_lock:
            self.auto = False
        self.timeline.append(("stop", time.perf_counter()))
        self._notify("warning", "Emergency stop pressed",
                     "Motion halts now." if self.busy else "Nothing was moving.")

    def home(self) -> bool:
        """Open the gripper and park the arm (after an emergency stop)."""
        return self._submit("Home arm", self._do_home)

    def _do_home(self) -> None:
        w = self._require_world()
        self._stop.clear()
        self._pace = None
        self._q_start = None
        self._progress("Returning home…")
        ok = w.go_home(on_joint_state=self._on_joint_state, stop=self._stop)
        self._stream(w.joint_state(), force=True)
        self._observe()
        self._changed("scene")
        if not ok:
            raise ConsoleError("could not park the arm (stopped, or no collision-free path); "
                               "Reset scene puts it back")

    def set_speed(self, speed: float) -> None:
        self.speed = max(0.0, float(speed))

    # ------------------------------------------------------------------ annotation

    def annotate(self, step_id: int, annotation: Annotation) -> None:
        """Save the operator's annotation of a session step (written at once)."""
        if self.recorder is None:
            raise ConsoleError("this console has no session folder")
        self.recorder.annotate(step_id, annotation)
        self._changed("annotation")

    # ------------------------------------------------------------------ helpers

    def _clear_step(self) -> None:
        self.proposal, self.grasp_index, self.step_id = None, 0, None
        self.approved = self.executed = self.auto = False
        self.operator = "pending"
        self.last_outcome = self.last_record = None

    def _new_episode(self, instruction: str) -> None:
        """A new episode for ``instruction`` ("" after a scene change: numbered when an
        instruction starts it)."""
        if instruction:
            self._episodes += 1
        self.episode = _Episode(self._episodes, instruction)

    def _require_world(self) -> Any:
        if self.world is None:
            if self.image_only is not None:
                raise ConsoleError("this scenario is a real image without a simulated scene: "
                                   "the robot cannot execute it (load one of our builds or a "
                                   "generated scene)")
            raise ConsoleError("no scene loaded yet")
        if self.image_only is not None:
            raise ConsoleError("a real FreeGraspData image is shown: load a simulated scene "
                               "(New scene, or a row of one of our builds) to run steps")
        return self.world

    def _require_pipeline(self) -> Pipeline:
        self.wait_backends()
        if self.pipeline is None:
            raise ConsoleError("no backends: choose them in the Backends panel and Apply")
        return self.pipeline

    def _require_pending(self) -> Proposal:
        p = self.proposal
        if p is None:
            raise ConsoleError("no proposal yet: type an instruction and press Run step")
        if self.executed:
            raise ConsoleError("this step was executed already: press Run step for the next one")
        return p

    def close(self) -> None:
        """Stop motion, wait for the worker and disconnect the simulation.

        A backend warm-up still running is not waited for beyond
        :data:`CLOSE_WARM_UP_WAIT`: loading a model can't be interrupted and touches neither
        the world nor the views once closed (its daemon thread ends with the process), so
        Ctrl+C during a slow start-up stops the console at once."""
        self._closed.set()
        self._stop.set()
        self._obs_ready.set()
        self.wait(30.0)
        self.wait_backends(CLOSE_WARM_UP_WAIT)
        if self.world is not None:
            _safe(self.world.close)
            self.world = None


def _warm_up(p: Pipeline) -> None:
    for stage in (p.localizer, p.reasoner, p.segmenter, p.grasper):
        fn = getattr(stage, "warm_up", None)
        if callable(fn):
            fn()


def _safe(fn: Callable[..., Any], *args: Any) -> Any:
    """Call a view or cleanup function; log, never raise (one bad view can't stop a job)."""
    try:
        return fn(*args)
    except Exception:
        log.exception("%s failed", getattr(fn, "__qualname__", fn))
        return None
