"""The console's actions, without a browser: one robot, one action at a time.

``Controller`` is the facade the panels and the web app call. It composes small parts,
one job each:

* :class:`console.jobs.JobRunner` — the worker thread and busy lock (a second action while
  one runs is refused, so a double click never executes twice; errors become
  notifications); the emergency stop is not a job and is never refused;
* :class:`console.sources.Sources` — the world and where it came from (generated scene,
  dataset row, real image), the dataset folder, the observation;
* :class:`console.step_flow.StepFlow` — propose, override, approve, execute, report, over
  the episode engine :class:`pipeline.episode.EpisodeStepper` (one success rule, one
  failure attribution, one record format with the headless loop);
* :class:`console.playback.Playback` — joint states paced and streamed to the views;
* the backends (built and warmed up in a thread of their own once the first scene is
  shown) and the session recorder.

Views (the viser app, or a test's recorder) implement :class:`ConsoleView` and are told
what changed; they read :attr:`Controller.state`, a frozen snapshot.

One step: ``run_step`` (propose on the current observation) -> ``approve`` (or
``override_mark`` / ``select_grasp`` / ``run_step`` again with an edited instruction) ->
``execute``. ``run_to_target`` does the same, and after each approval executes and
proposes the next step until the episode ends (target placed, a failure of the stop
setting, an emergency stop or the step limit).
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from console.access import DataRoots
from console.jobs import JobRunner
from console.observers import tab_name
from console.playback import Playback
from console.sources import Sources
from console.state import (
    FAILURE_KINDS,
    Annotation,
    ConsoleError,
    ConsoleState,
    ConsoleView,
    ImageScenario,
    SceneSource,
)
from console.step_flow import MAX_STEPS, StepFlow
from console.worlds import SimWorlds, WorldFactory
from pipeline.backends import BackendChoice
from pipeline.episode import STOP_SETTINGS, EpisodeConfig
from pipeline.step import Pipeline, Proposal
from scenes.errors import FreeGraspError
from scenes.views import Observation

__all__ = ["FAILURE_KINDS", "MAX_STEPS", "Annotation", "ConsoleError", "ConsoleState",
           "ConsoleView", "Controller", "ImageScenario", "SceneSource"]

log = logging.getLogger("freegrasp.console")

CLOSE_WARM_UP_WAIT = 2.0
DEMO_TRIES = 5
"""Seeds a difficulty wish tries, from the one asked for, before it gives up."""
"""How long :meth:`Controller.close` waits for a backend warm-up still running [s]."""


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
        stop_on: the failure kinds that end an episode (the paper's stop settings; default
            ("P", "M"): a segmentation slip the operator approved does not end it).
    """

    def __init__(self, choice: BackendChoice | None = None, recorder: Any = None,
                 speed: float = 1.0, stream_hz: float = 60.0,
                 world_kw: dict[str, Any] | None = None, pipeline: Pipeline | None = None,
                 worlds: WorldFactory | None = None,
                 data_roots: DataRoots | None = None,
                 stop_on: tuple[str, ...] = STOP_SETTINGS["PM"]) -> None:
        self.choice = choice or BackendChoice()
        self._given_pipeline = pipeline
        self.pipeline: Pipeline | None = None
        self.recorder = recorder
        self.views: list[ConsoleView] = []
        self.timeline: deque[tuple[str, float]] = deque(maxlen=10_000)
        self.state_lock = threading.RLock()
        self.stop_event = threading.Event()
        self.sources = Sources(worlds or SimWorlds(), dict(world_kw or {}),
                               data_roots or DataRoots.of([Path.cwd()]), self.state_lock)
        self.jobs = JobRunner(self.notify, self._on_busy, self.timeline)
        self.jobs.on_end = lambda: self.progress(None)
        self.playback = Playback(self.views, speed, stream_hz, self.sources.outside_red_bin,
                                 self.progress, self.stop_event, self.timeline, _safe)
        self.steps = StepFlow(self, EpisodeConfig(MAX_STEPS, stop_on))
        self._warm_thread: threading.Thread | None = None
        self._obs_ready = threading.Event()
        self.warm_up_ended = threading.Event()
        """Set once the start-up warm-up of the backends ended, ready or failed."""
        self._closed = threading.Event()
        self._actor = threading.local()  # the tab acting in a GUI callback's thread
        self.job_actor = tab_name(None)  # who started the action now running

    # ------------------------------------------------------------------ read-only views

    @property
    def worlds(self) -> WorldFactory:
        return self.sources.worlds

    @property
    def world_kw(self) -> dict[str, Any]:
        return self.sources.world_kw

    @property
    def data_roots(self) -> DataRoots:
        return self.sources.data_roots

    @property
    def world(self) -> Any:
        return self.sources.world

    @property
    def source(self) -> SceneSource | None:
        return self.sources.source

    @property
    def obs(self) -> Observation | None:
        return self.sources.obs

    @property
    def image_only(self) -> ImageScenario | None:
        return self.sources.image_only

    @property
    def dataset(self) -> Any:
        return self.sources.dataset

    @property
    def target(self) -> int | None:
        """The scenario's target instance (simulator truth, for judging), or None."""
        return self.sources.target

    @target.setter
    def target(self, instance: int | None) -> None:
        self.sources.target = instance

    @property
    def instruction_hint(self) -> str | None:
        return self.sources.hint

    @property
    def proposal(self) -> Proposal | None:
        return self.steps.proposal

    @property
    def grasp_index(self) -> int:
        return self.steps.grasp_index

    @property
    def approved(self) -> bool:
        return self.steps.approved

    @property
    def executed(self) -> bool:
        return self.steps.executed

    @property
    def operator(self) -> str:
        return self.steps.operator

    @property
    def auto(self) -> bool:
        return self.steps.auto

    @property
    def step_id(self) -> int | None:
        return self.steps.step_id

    @property
    def last_outcome(self) -> Any:
        return self.steps.last_outcome

    @property
    def last_record(self) -> Any:
        return self.steps.last_record

    @property
    def last_pick(self) -> Any:
        return self.steps.last_pick

    @property
    def episode(self) -> Any:
        """The episode in progress (an :class:`pipeline.episode.EpisodeStepper`, or None)."""
        return self.steps.stepper

    @property
    def speed(self) -> float:
        return self.playback.speed

    @property
    def busy(self) -> str | None:
        return self.jobs.busy

    @property
    def is_busy(self) -> bool:
        return self.jobs.busy is not None

    # ------------------------------------------------------------------ views

    def add_view(self, view: ConsoleView) -> None:
        self.views.append(view)

    @property
    def state(self) -> ConsoleState:
        with self.state_lock:
            steps = tuple(self.recorder.summaries()) if self.recorder is not None else ()
            s, f = self.sources, self.steps
            return ConsoleState(
                busy=self.busy, source=s.source, obs=s.obs, proposal=f.proposal,
                grasp_index=f.grasp_index, approved=f.approved, executed=f.executed,
                operator=f.operator, auto=f.auto, instruction=f.instruction,
                instruction_hint=s.hint, episode=f.number, episode_step=f.k,
                step_id=f.step_id, last_outcome=f.last_outcome, last_record=f.last_record,
                target=s.target, choice=self.choice,
                backends=self.pipeline.backends if self.pipeline else {},
                dataset_root=s.dataset.root if s.dataset is not None else None,
                dataset_rows=len(s.dataset) if s.dataset is not None else 0,
                image_only=s.image_only,
                session=self.recorder.folder if self.recorder is not None else None,
                session_steps=steps, speed=self.speed,
                objects_out=dict(self.playback.objects_out or s.objects_out), plan=f.plan)

    def changed(self, *what: str) -> None:
        """Tell every view what changed (they read :attr:`state`)."""
        self.timeline.append(("changed:" + ",".join(what), time.perf_counter()))
        state = self.state
        for v in self.views:
            _safe(v.update, state, frozenset(what))

    def notify(self, level: str, title: str, body: str) -> None:
        """A notification for the operator (``level``: info, warning, error); logged too."""
        getattr(log, {"error": "error", "warning": "warning"}.get(level, "info"))(
            "%s: %s", title, body)
        for v in self.views:
            _safe(v.notify, level, title, body)

    def progress(self, text: str | None) -> None:
        """The progress line of the running action (None: clear it)."""
        for v in self.views:
            _safe(v.progress, text)

    def mark(self, event: str) -> None:
        """Note an event on the timeline (for ``freegrasp bench console``)."""
        self.timeline.append((event, time.perf_counter()))

    def _on_busy(self, label: str | None) -> None:
        self.changed("busy")

    # ------------------------------------------------------------------ jobs

    @contextlib.contextmanager
    def acting(self, client_id: int | None) -> Iterator[None]:
        """Actions started in this block are the tab ``client_id``'s (None: whoever acts
        already, else the console itself, e.g. its start)."""
        prev = getattr(self._actor, "name", None)
        if client_id is not None:
            self._actor.name = tab_name(client_id)
        try:
            yield
        finally:
            self._actor.name = prev

    @property
    def actor(self) -> str:
        """Who is acting in this thread: ``tab N``, or "the console"."""
        return getattr(self._actor, "name", None) or tab_name(None)

    def log_action(self, action: str, by: str | None = None, accepted: bool = True,
                   detail: dict[str, Any] | None = None) -> None:
        """One line of the session's action log (``actions.jsonl``): what, by which tab."""
        if self.recorder is not None and hasattr(self.recorder, "log_action"):
            self.recorder.log_action(action, by or self.actor, accepted, detail)

    def _submit(self, label: str, fn: Callable[..., None], *args: Any) -> bool:
        actor = self.actor

        def job(*a: Any) -> None:
            self.job_actor = actor
            fn(*a)

        ok = self.jobs.submit(label, job, *args)
        self.log_action(label, actor, ok)
        return ok

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the running action ends (True) or ``timeout`` [s] passes (False)."""
        return self.jobs.wait(timeout)

    # ------------------------------------------------------------------ start and scenes

    def start(self, seed: int = 0, n_objects: int | None = None, dataset: Path | None = None,
              row: int | None = None, difficulty: str | None = None) -> bool:
        """Load the first scene (generated, with a target of ``difficulty`` when wished, see
        :meth:`new_scene`; or ``row`` of ``dataset``); once it is shown, the backends are
        built and warmed up in another thread. The action ends when the scene is shown; a
        step asked for before the backends are warm waits for them (:meth:`wait_backends`)."""
        self._warm_thread = threading.Thread(target=self._warm, daemon=True,
                                             name="console-warm-up")
        self._warm_thread.start()
        return self._submit("Start", self._do_start, seed, n_objects, dataset, row, difficulty)

    def _do_start(self, seed: int, n_objects: int | None, dataset: Path | None,
                  row: int | None, difficulty: str | None = None) -> None:
        self.progress("Loading the scene…")
        try:
            if dataset is not None:
                self._do_open_dataset(dataset)
            if dataset is not None and row is not None:
                self._do_load_scenario(row)
            else:
                self._do_new_scene(seed, n_objects, difficulty)
        finally:
            self._obs_ready.set()
        self.mark("scene_ready")
        self.notify("info", "Console ready", f"{self.source.label if self.source else ''}. "
                    "Type an instruction and press Run step.")

    def new_scene(self, seed: int, n_objects: int | None = None,
                  difficulty: str | None = None) -> bool:
        """Generate scene ``seed``; with a ``difficulty`` wish (Easy, Medium, Hard), the
        first of seeds ``seed .. seed + DEMO_TRIES - 1`` that has a target of it, which
        becomes the scenario with a suggested instruction (:mod:`console.suggest`)."""
        return self._submit("New scene", self._do_new_scene, int(seed), n_objects, difficulty)

    def _do_new_scene(self, seed: int, n_objects: int | None,
                      difficulty: str | None = None) -> None:
        if difficulty is None:
            self.progress(f"Generating scene {seed} (physics settling)…")
            world, source = self.sources.generated(seed, n_objects)
            self._replace_world(world, source, target=None, hint=None)
            return
        from console.suggest import suggest

        first: tuple[Any, SceneSource] | None = None
        for s in range(seed, seed + DEMO_TRIES):
            self.progress(f"Generating scene {s} (physics settling), looking for a "
                          f"{difficulty} target…")
            world, source = self.sources.generated(s, n_objects)
            truth = world.observe().truth
            found = suggest(truth, difficulty, s) if truth is not None else None
            if found is not None:
                if first is not None:
                    _safe(first[0].close)
                self._replace_world(world, source, target=found.target,
                                    hint=found.instructions[0])
                self.notify("info", f"A {found.difficulty} target",
                            f"Scene {s}: try \"{found.instructions[0]}\" (or "
                            + " / ".join(f'"{t}"' for t in found.instructions[1:]) + ")")
                return
            if first is None:
                first = (world, source)
            else:
                _safe(world.close)
        assert first is not None
        self._replace_world(first[0], first[1], target=None, hint=None)
        self.notify("warning", f"No {difficulty} target",
                    f"scenes {seed}..{seed + DEMO_TRIES - 1} have none; showing scene {seed}")

    def reset_scene(self) -> bool:
        """Back to the loaded scene: objects where they were, arm parked."""
        return self._submit("Reset scene", self._do_reset)

    def _do_reset(self) -> None:
        w = self.require_world()
        self.progress("Resetting the scene…")
        w.reset()
        self._replace_world(w, self.source, self.target, self.instruction_hint)

    def _replace_world(self, world: Any, source: SceneSource | None, target: int | None,
                       hint: str | None) -> None:
        with self.state_lock:
            old = self.sources.adopt(world, source, target, hint)
            self.steps.clear()
        if old is not None:
            _safe(old.close)
        self.observe()
        js = world.joint_state()
        for v in self.views:
            _safe(v.joint_state, js, self.sources.objects_out)
        self.changed("scene", "proposal", "episode", "scenario")

    def observe(self) -> None:
        """Render the camera image of the current world (the next step's observation)."""
        self.progress("Observing (rendering the camera image)…")
        self.sources.observe()
        self.playback.objects_out = self.sources.objects_out

    def object_model(self, instance: int) -> Any:
        """The catalog model (mesh, face colours) of an object of the current world."""
        return self.require_world().model(instance)

    # ------------------------------------------------------------------ datasets

    def open_dataset(self, root: Path | str) -> bool:
        """Open the dataset folder ``root`` (as typed in the Dataset panel): refused with a
        notification unless it lies under one of :attr:`data_roots`."""
        try:
            folder = self.sources.resolve_dataset(root)
        except FreeGraspError as err:
            log.warning("dataset folder refused: %s", err)
            self.notify("warning", "Dataset", str(err))
            return False
        return self._submit("Open dataset", self._do_open_dataset, folder)

    def _do_open_dataset(self, root: Path) -> None:
        ds = self.sources.open_dataset(root)
        self.changed("dataset")
        self.notify("info", "Dataset opened", f"{ds.root}: {len(ds)} rows, "
                    f"{len(ds.scene_ids)} scenes")

    def scenario(self, row: int) -> Any:
        return self.sources.scenario(row)

    def scene_folder(self, row: int) -> Path | None:
        """The simulated scene folder of a row (ours), or None (a real FreeGraspData row)."""
        return self.sources.scene_folder(row)

    def load_scenario(self, row: int) -> bool:
        return self._submit("Load scenario", self._do_load_scenario, int(row))

    def _do_load_scenario(self, row: int) -> None:
        s = self.scenario(row)
        if self.scene_folder(row) is not None:
            self.progress(f"Loading scene {s.scene_id} into the simulation…")
            world, source, s = self.sources.dataset_world(row)
            self._replace_world(world, source, s.target_instance, s.annotation)
            return
        with self.state_lock:
            self.sources.show_image(row)
            self.steps.clear()
        self.changed("scenario", "proposal", "episode")
        self.notify("info", "Real FreeGraspData row",
                    "This row has an image but no simulated scene: its instruction and "
                    "ground truth are shown; the robot cannot execute it.")

    # ------------------------------------------------------------------ backends

    def _warm(self) -> None:
        # The scene first: the backends' imports (torch above all) hold the interpreter
        # lock, and built beside the scene they would show it later and be ready no
        # sooner. Nothing the scene job runs may use scipy's array-checked functions
        # (Rotation, interpolation): while torch is half imported they read
        # sys.modules["torch"].Tensor and fail (tests/console/test_warm_up_order.py).
        try:
            self._obs_ready.wait(120.0)
            p = self._given_pipeline or self.choice.build()
            _warm_up(p)
            if self.obs is not None:  # the first call of a pipeline costs extra
                try:
                    p.propose(self.obs, "the object")
                except FreeGraspError:  # e.g. a backend that needs a target: fine here
                    log.debug("warm-up step failed", exc_info=True)
            if self._closed.is_set():  # closed while warming up: nobody to tell
                return
            with self.state_lock:
                self.pipeline = p
            self.mark("backends_ready")
            self.changed("backends")
            self.notify("info", "Backends ready", ", ".join(f"{k} {v}" for k, v in
                                                            p.backends.items()))
        except Exception as err:
            log.exception("starting the backends failed")
            self.notify("error", "Backends failed to start",
                        f"{type(err).__name__}: {err}. Choose others in the Backends panel.")
        finally:
            self.warm_up_ended.set()

    def wait_backends(self, timeout: float | None = None) -> bool:
        """Block until the start-up warm-up of the backends ended (True) or ``timeout``."""
        t = self._warm_thread
        if t is not None and t.is_alive():
            if threading.current_thread() is not t:
                self.progress("Waiting for the backends to warm up…")
            t.join(timeout)
            return not t.is_alive()
        return True

    def set_backends(self, choice: BackendChoice) -> bool:
        return self._submit("Backends", self._do_set_backends, choice)

    def _do_set_backends(self, choice: BackendChoice) -> None:
        self.wait_backends()
        self.progress(f"Starting backends {choice}…")
        p = choice.build()
        _warm_up(p)
        with self.state_lock:
            self.choice, self.pipeline = choice, p
        self.changed("backends")
        self.notify("info", "Backends ready", ", ".join(f"{k} {v}" for k, v in p.backends.items()))

    # ------------------------------------------------------------------ steps

    def run_step(self, instruction: str) -> bool:
        """Propose one step for ``instruction`` on the current observation."""
        return self._submit("Run step", self.steps.run, instruction, False)

    def run_to_target(self, instruction: str) -> bool:
        """Propose, wait for approval, execute, repeat until the episode ends."""
        return self._submit("Run to target", self.steps.run, instruction, True)

    def rerun(self, instruction: str) -> bool:
        """Propose the current step again with an edited instruction (same observation,
        same episode memory); the replaced proposal stays in the session as superseded."""
        return self._submit("Re-run", self.steps.rerun, instruction)

    def override_mark(self, mark_id: int) -> bool:
        """Choose another mark: re-segment and re-grasp it (then approve)."""
        return self._submit("Override", self.steps.override, int(mark_id))

    def select_grasp(self, index: int) -> bool:
        """Choose another grasp candidate of the current proposal (0-based); runs at once
        (refused while an action runs)."""
        if not self.jobs.try_now():
            self.notify("warning", "Busy", f"'{self.busy}' is running; the grasp is kept.")
            return False
        try:
            with self.state_lock:
                replan = self.steps.select_grasp(int(index))
        except ConsoleError as err:
            self.notify("warning", "Grasp not changed", str(err))
            return False
        finally:
            self.jobs.release()
        self.log_action("Select grasp", detail={"grasp": int(index)})
        self.changed("grasp")
        if replan:  # approved: the new grasp's motion is previewed before Execute
            self._submit("Plan", self.steps.replan)
        return True

    def approve(self) -> bool:
        """Accept the proposal (its selected grasp). In run-to-target mode, execute it."""
        return self._submit("Approve", self.steps.approve)

    def execute(self) -> bool:
        """Pick with the approved proposal's selected grasp and place in the blue bin."""
        return self._submit("Execute", self.steps.execute)

    def step_meta(self) -> dict[str, Any]:
        """What a session line says about where the step happened."""
        src = self.source
        meta: dict[str, Any] = {"by": self.job_actor,
                                "episode": self.steps.number, "episode_step": self.steps.k,
                                "backends": self.pipeline.backends if self.pipeline else {},
                                "labels": self.choice.labels, "target_instance": self.target}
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

    # ------------------------------------------------------------------ motion

    def stop(self) -> None:
        """Emergency stop: halts the arm at the next control tick. Never refused."""
        self.stop_event.set()
        with self.state_lock:
            self.steps.auto = False
        self.mark("stop")
        self.log_action("Emergency stop")
        self.notify("warning", "Emergency stop pressed",
                    "Motion halts now." if self.busy else "Nothing was moving.")

    def home(self) -> bool:
        """Open the gripper and park the arm (after an emergency stop)."""
        return self._submit("Home arm", self._do_home)

    def _do_home(self) -> None:
        w = self.require_world()
        self.stop_event.clear()
        self.playback.begin(None)
        self.progress("Returning home…")
        ok = w.go_home(on_joint_state=self.playback.on_joint_state, stop=self.stop_event)
        self.playback.stream(w.joint_state(), force=True)
        self.observe()
        self.changed("scene")
        if not ok:
            raise ConsoleError("could not park the arm (stopped, or no collision-free path); "
                               "Reset scene puts it back")

    def set_speed(self, speed: float) -> None:
        self.playback.speed = max(0.0, float(speed))

    # ------------------------------------------------------------------ annotation

    def annotate(self, step_id: int, annotation: Annotation) -> None:
        """Save the operator's annotation of a session step (written at once)."""
        if self.recorder is None:
            raise ConsoleError("this console has no session folder")
        self.recorder.annotate(step_id, annotation)
        self.log_action("Annotate", detail={"step": int(step_id)})
        self.changed("annotation")

    # ------------------------------------------------------------------ checks

    def require_world(self) -> Any:
        return self.sources.require_world()

    def require_pipeline(self) -> Pipeline:
        self.wait_backends()
        if self.pipeline is None:
            raise ConsoleError("no backends: choose them in the Backends panel and Apply")
        return self.pipeline

    def close(self) -> None:
        """Stop motion, wait for the worker and disconnect the simulation.

        A backend warm-up still running is not waited for beyond
        :data:`CLOSE_WARM_UP_WAIT`: loading a model can't be interrupted and touches neither
        the world nor the views once closed (its daemon thread ends with the process), so
        Ctrl+C during a slow start-up stops the console at once."""
        self._closed.set()
        self.stop_event.set()
        self._obs_ready.set()
        self.wait(30.0)
        self.wait_backends(CLOSE_WARM_UP_WAIT)
        if self.world is not None:
            _safe(self.world.close)
            self.sources.world = None


def _warm_up(p: Pipeline) -> None:
    for stage in (p.localizer, p.recognizer, p.reasoner, p.segmenter, p.grasper):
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
