"""The operator console: a viser web app over a :class:`console.controller.Controller`.

``ConsoleApp`` owns the viser server, draws the 3D scene (:mod:`console.scene_draw`), the
robot (:mod:`console.robot_view`) and the panels (:mod:`console.panels`), and implements
:class:`console.controller.ConsoleView`: the controller tells it what changed, from its
worker thread. Everything lives on ``server.scene`` / ``server.gui``, so every browser
tab sees (and drives) the same robot.

In 3D, clicking a mark's sphere (under its number; viser labels take no clicks) overrides
the decision with that mark, and clicking a grasp's knob (at the end of its approach stem)
selects that candidate.

Run it with ``freegrasp console`` (see ``--help``), or::

    app = ConsoleApp(Controller(), host="127.0.0.1", port=8080)
    app.start(seed=0)
    app.serve_forever()
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from console.access import AccessPolicy, guarded_viser_server, page_url
from console.controller import Controller
from console.history import HistoryPanel
from console.observers import ALL_CHANGES, ObserverPanel, tab_name
from console.panels import (
    AnnotatePanel,
    BackendPanel,
    DatasetPanel,
    DecisionPanel,
    ExecutePanel,
    GraspPanel,
    InstructionPanel,
    ScenePanel,
    StatusPanel,
    guarded,
)
from console.plan_panel import PlanPanel
from console.plan_view import PlanView
from console.scene_draw import FIRST_PICK_RGB, TARGET_RGB, SceneDrawer, graph_arrows
from console.state import ConsoleState

log = logging.getLogger("freegrasp.console")

CAMERA_POSITION = (1.02, -0.78, 0.72)
CAMERA_LOOK_AT = (0.34, -0.16, 0.1)
NOTIFY_COLOUR = {"info": "blue", "warning": "yellow", "error": "red"}


class ConsoleApp:
    """The web console. ``port=0`` picks a free port (see :attr:`port`). Requests whose
    ``Host`` or ``Origin`` is not the console's own address are refused
    (:mod:`console.access`); ``policy`` widens that for ``--allow-remote``."""

    def __init__(self, controller: Controller, host: str = "127.0.0.1", port: int = 8080,
                 seed: int = 0, dataset: str = "", robot: bool = True,
                 policy: AccessPolicy | None = None, observers: bool = False,
                 robot_keep: float | None = None) -> None:
        self.ctl = controller
        if port == 0:
            port = free_port(host)
        self.policy = policy or AccessPolicy.for_bind(host)
        self.server = guarded_viser_server(host, port, self.policy)
        self.host = host
        self.port = self.server.get_port()
        self.server.gui.configure_theme(control_width="large", show_share_button=False,
                                        dark_mode=False)
        cam = self.server.initial_camera
        cam.position, cam.look_at, cam.up = CAMERA_POSITION, CAMERA_LOOK_AT, (0.0, 0.0, 1.0)
        self.draw = SceneDrawer(self.server)
        self.robot = None
        if robot:
            from console.robot_view import RobotView

            self.robot = RobotView(self.server) if robot_keep is None else \
                RobotView(self.server, keep=robot_keep)
        self.notifications: deque[tuple[float, str, str, str]] = deque(maxlen=200)
        self.shown: deque[tuple[str, float]] = deque(maxlen=10_000)
        self._lock = threading.RLock()
        self._world_id: int | None = None
        self._workcell: Any = None  # the workcell drawn (sent once while it stays the same)
        self._truth_key: Any = None
        self.plan_view = PlanView(self.server, ghost=robot)
        self._seed, self._dataset = seed, dataset
        self.observers = observers
        self.operator: int | None = None  # the tab holding control (observer mode)
        self.watchers: dict[int, ObserverPanel] = {}
        self._drop_panels()
        self._history_step: Any = None  # a recorded step shown in 3D instead of the live scene
        self.draw.may_click = self._may_act
        self.draw.acting = lambda event: controller.acting(getattr(event, "client_id", None))
        if observers:  # the controls go to one tab at a time (viser's per-client GUI)
            self.server.on_client_connect(self._connected)
            self.server.on_client_disconnect(self._left)
        else:  # one shared set of controls: every tab drives the same robot
            self._install(self.server.gui)
        controller.add_view(self)
        self.update(controller.state, frozenset({"busy", "backends"}))

    def _drop_panels(self) -> None:
        """No control panels (observer mode while no tab holds control)."""
        self.panels: list[Any] = []
        self.status = self.instruction = self.decision = self.grasps = None  # type: ignore[assignment]
        self.execute = self.plan = self.scene = self.dataset = None  # type: ignore[assignment]
        self.backends = self.annotate = self.history = None  # type: ignore[assignment]

    def _install(self, gui: Any) -> None:
        """Build the control panels on ``gui`` (the server's, or the operator tab's)."""
        ctl = self.ctl
        self.status = StatusPanel(gui, ctl)
        self.instruction = InstructionPanel(gui, ctl)
        self.decision = DecisionPanel(gui, ctl, self.instruction)
        self.grasps = GraspPanel(gui, ctl)
        self.execute = ExecutePanel(gui, ctl)
        self.plan = PlanPanel(gui, ctl, self.plan_view)
        self.scene = ScenePanel(gui, ctl, self._seed)
        self.dataset = DatasetPanel(gui, ctl, self._dataset)
        self.backends = BackendPanel(gui, ctl)
        self.annotate = AnnotatePanel(gui, ctl)
        self.history = HistoryPanel(gui, ctl, self._show_history)
        self.panels = [self.status, self.instruction, self.decision, self.grasps, self.execute,
                       self.plan, self.scene, self.dataset, self.backends, self.annotate,
                       self.history]
        self.scene.truth.on_update(guarded(ctl, lambda _e: self._refresh_truth(force=True)))

    # ------------------------------------------------------------------ observer mode

    def _connected(self, client: Any) -> None:
        with self._lock:
            if self.operator is None:
                self._give_control(client)
            else:
                self.watchers[client.client_id] = ObserverPanel(client.gui, client.client_id)
                self.watchers[client.client_id].refresh(self.ctl.state, self.operator)
        self.ctl.log_action("tab connected", tab_name(client.client_id),
                            detail={"role": "operator" if self.operator == client.client_id
                                    else "observer"})

    def _give_control(self, client: Any) -> None:
        self.operator = client.client_id
        self._install(client.gui)
        self.update(self.ctl.state, ALL_CHANGES)
        client.add_notification("You have control", "Other tabs watch this console without "
                                "controls.", color="green", auto_close_seconds=8.0)

    def _left(self, client: Any) -> None:
        with self._lock:
            self.watchers.pop(client.client_id, None)
            if client.client_id != self.operator:
                return
            self.operator = None
            self._drop_panels()  # they went with the operator's tab
            clients = self.server.get_clients()
            for cid in sorted(self.watchers):  # the longest-watching tab takes over
                if cid in clients:
                    self.watchers.pop(cid).remove()
                    self._give_control(clients[cid])
                    break
            for w in self.watchers.values():
                w.refresh(self.ctl.state, self.operator)
        self.ctl.log_action("control passed", tab_name(self.operator)
                            if self.operator is not None else "nobody",
                            detail={"from": tab_name(client.client_id)})

    def _may_act(self, event: Any) -> bool:
        """Whether the tab behind a 3D click may act (in observer mode, the operator's only)."""
        cid = getattr(event, "client_id", None)
        if not self.observers or cid == self.operator:
            return True
        client = getattr(event, "client", None)
        if client is not None:
            client.add_notification("This tab only watches", f"{tab_name(self.operator)} "
                                    "holds control.", color="yellow", auto_close_seconds=5.0)
        return False

    @property
    def url(self) -> str:
        """The page's address, with the access token when the console needs one."""
        return page_url(self.host, self.port, self.policy)

    # ------------------------------------------------------------------ ConsoleView

    def update(self, state: ConsoleState, changed: frozenset[str]) -> None:
        with self._lock:
            if self._history_step is not None and changed & {"scene", "scenario", "proposal"}:
                self._history_step = None  # the live scene moved on: show it
                if self.history is not None:
                    self.history.leave_3d()
                changed = changed | {"scene", "proposal"}
            if changed & {"scene", "scenario"}:
                self._draw_scene(state)
            if changed & {"proposal", "scene", "scenario"}:
                self._draw_proposal(state)
            elif "grasp" in changed:
                self.draw.select_grasp(state.grasp_index)
            if state.plan is not self.plan_view.shown:
                self.plan_view.show(state.plan)
            for panel in self.panels:
                try:
                    panel.refresh(state, changed)
                except Exception:
                    log.exception("refreshing %s failed", type(panel).__name__)
            for watcher in list(self.watchers.values()):
                try:
                    watcher.refresh(state, self.operator)
                except Exception:  # a tab closing mid-call
                    log.debug("refreshing an observer failed", exc_info=True)
            if changed & {"scene", "scenario", "proposal"}:
                self._refresh_truth(state)
            now = time.perf_counter()
            for what in changed:
                self.shown.append((what, now))

    def joint_state(self, js: Any, objects: dict[int, np.ndarray]) -> None:
        if self.robot is not None:
            self.robot.show(js.q, js.gripper, tuple(js.names))
        self.draw.draw_objects(objects, self.ctl.object_model)

    def notify(self, level: str, title: str, body: str) -> None:
        self.notifications.append((time.time(), level, title, body))
        for client in list(self.server.get_clients().values()):
            try:
                client.add_notification(title, body, color=NOTIFY_COLOUR.get(level, "blue"),
                                        auto_close_seconds=None if level == "error" else 8.0)
            except Exception:  # a tab closing mid-call
                log.debug("notification to client %s failed", client.client_id, exc_info=True)

    def progress(self, text: str | None) -> None:
        if self.status is not None:
            self.status.progress(text)

    # ------------------------------------------------------------------ drawing

    def _draw_scene(self, state: ConsoleState) -> None:
        world = self.ctl.world
        if world is not None and id(world) != self._world_id:
            if world.workcell != self._workcell:  # the same cell is not sent again
                self.draw.draw_workcell(world.workcell)
                self._workcell = world.workcell
            self._world_id = id(world)
            self.draw.clear_objects()
        if state.image_only is not None:
            self.draw.draw_observation(None)
            self.draw.clear_objects()
            return
        self.draw.draw_observation(state.obs)
        if world is not None:
            self.draw.draw_objects(state.objects_out, self.ctl.object_model)

    def _draw_proposal(self, state: ConsoleState) -> None:
        p = state.proposal
        if p is None or state.image_only is not None:
            self.draw.clear_proposal()
            return
        if state.executed:  # the cloud is a new observation: old marks would float
            self.draw.clear_proposal()
            return
        on_mark = guarded(self.ctl, self._clicked_mark)
        self.draw.draw_marks(p.obs, p.marks, p.decision.mark_id, on_mark)
        self.draw.draw_grasps(p.grasps, state.grasp_index,
                              guarded(self.ctl, self.ctl.select_grasp), p.refused_grasps,
                              p.pushes[0] if p.pushes else None)
        self.draw.highlight(p.mask.mask if p.mask is not None else None, self._overlay(state))
        self._draw_graph(state)

    def _draw_graph(self, state: ConsoleState) -> None:
        """The occlusion graph the reasoner estimated, as arrows between the marks (the
        chain to the target highlighted); with "Show ground truth", beside the true one."""
        from console.recording import beliefs, true_mark_edges
        from console.session import truth_json

        p = state.proposal
        if p is None or state.executed or state.image_only is not None:
            self.draw.draw_graph(None, (), ())
            return
        b = beliefs({"decision": {"raw": p.decision.raw}})
        truth = true_mark_edges(truth_json(p)) if self._truth_shown() else None
        self.draw.draw_graph(p.obs, p.marks, graph_arrows(
            set(b.edges) if b else set(), b.chain_edges if b else set(), truth,
            b.probability if b else None))

    def _show_history(self, step: Any) -> None:
        """Draw a recorded step (a :class:`console.recording.RecordedStep`) in 3D in place of
        the live scene, with the occlusion graph it believed; None: the live scene again."""
        from console.history import draw_recorded_step
        from console.recording import beliefs

        with self._lock:
            if step is None:
                if self._history_step is not None:
                    self._history_step = None
                    state = self.ctl.state
                    self._draw_scene(state)
                    self._draw_proposal(state)
                return
            self._history_step = step
            obs = draw_recorded_step(self.draw, step)
            b = beliefs(step.record)
            self.draw.draw_graph(obs, step.marks(), graph_arrows(
                set(b.edges) if b else set(), b.chain_edges if b else set(), None,
                b.probability if b else None))

    def _clicked_mark(self, mark_id: int) -> None:
        p = self.ctl.proposal
        if p is not None and p.decision.mark_id == mark_id:
            return
        self.ctl.override_mark(mark_id)

    # ------------------------------------------------------------------ ground truth

    def _truth(self, state: ConsoleState) -> tuple[Any, np.ndarray, dict[int, str], int | None] | None:
        """(graph, instance map, class names, target) of what is shown, or None."""
        if state.image_only is not None:
            s = state.source.scenario if state.source else None
            return (state.image_only.graph, state.image_only.instances, {},
                    s.target_instance if s is not None else None)
        obs = state.obs
        if obs is None or obs.truth is None:
            return None
        t = obs.truth
        target = state.target
        p = state.proposal
        if target is None and p is not None and not state.executed:
            tid = p.decision.target_id if p.decision.target_id is not None else \
                (p.decision.mark_id if p.decision.is_target else None)
            m = next((m for m in p.marks if m.id == tid), None)
            if m is not None:
                u, v = int(round(m.uv[0])), int(round(m.uv[1]))
                h, w = t.instances.shape
                target = int(t.instances[min(max(v, 0), h - 1), min(max(u, 0), w - 1)]) or None
        names = {o.instance: o.class_name for o in t.scene.objects}
        return t.graph, t.instances, names, target

    def _truth_shown(self) -> bool:
        """The operator's "Show ground truth" (off while no tab holds the controls)."""
        return self.scene is not None and bool(self.scene.truth.value)

    def _overlay(self, state: ConsoleState) -> list[tuple[np.ndarray, tuple[int, int, int]]]:
        if not self._truth_shown():
            return []
        tr = self._truth(state)
        if tr is None or state.image_only is not None:
            return []
        graph, inst, _, target = tr
        if target is None or target not in graph.ids:
            return []
        out = [(inst == i, FIRST_PICK_RGB) for i in graph.first_picks(target) if i != target]
        return [*out, (inst == target, TARGET_RGB)]

    def _refresh_truth(self, state: ConsoleState | None = None, force: bool = False) -> None:
        state = state or self.ctl.state
        panel = self.scene
        if panel is None:
            return
        show = bool(panel.truth.value)
        panel.truth_text.visible = panel.truth_image.visible = show
        if not show:
            self.draw.draw_truth(())
            if force:
                self._draw_overlay(state)
            return
        tr = self._truth(state)
        if tr is None:
            panel.truth_text.content = "*No ground truth for this view.*"
            panel.truth_image.visible = False
            self.draw.draw_truth(())
            return
        graph, inst, names, target = tr
        key = (id(inst), target, show)
        if key == self._truth_key and not force:
            return
        self._truth_key = key
        from scenes.show import compose

        rgb = state.image_only.rgb if state.image_only is not None else state.obs.rgb  # type: ignore[union-attr]
        first = tuple(graph.first_picks(target)) if target in graph.ids else ()
        img = compose(rgb, inst, graph, names, target, first)[..., ::-1]
        panel.truth_image.image = np.ascontiguousarray(img)
        edges = ", ".join(f"{a}→{b}" for a, b, _ in graph.edges()) or "none"

        def name(i: int) -> str:
            return f"{i} ({names[i]})" if i in names else str(i)

        src = "scenario target" if state.source and state.source.scenario is not None \
            else "the reasoner's target"
        lines = []
        if target is not None and target in graph.ids:
            lines += [f"**Target** ({src}): object {name(target)} · "
                      f"{graph.difficulty(target).value}",
                      f"**Acceptable first picks**: {', '.join(name(i) for i in first)}",
                      f"Pick order: {' → '.join(name(i) for i in graph.grasp_sequence(target))}"]
        else:
            lines.append("*No target known: the reasoner has not named one yet.*")
        lines += [f"Free objects: {', '.join(name(i) for i in graph.free_objects())}",
                  f"Occlusion edges (a hides b): {edges}"]
        panel.truth_text.content = "  \n".join(lines)
        labels = []
        if state.image_only is None and state.obs is not None:
            labels = _truth_labels(state, names, target, first)
        self.draw.draw_truth(labels)
        self._draw_overlay(state)

    def _draw_overlay(self, state: ConsoleState) -> None:
        p = state.proposal
        mask = p.mask.mask if p is not None and p.mask is not None and not state.executed else None
        self.draw.highlight(mask, self._overlay(state))
        self._draw_graph(state)

    # ------------------------------------------------------------------ lifecycle

    def start(self, seed: int = 0, n_objects: int | None = None, dataset: Any = None,
              row: int | None = None, difficulty: str | None = None) -> bool:
        return self.ctl.start(seed, n_objects, dataset, row, difficulty)

    def serve_forever(self) -> None:
        try:
            self.server.sleep_forever()
        finally:
            self.close()

    def close(self) -> None:
        self.plan_view.stop()
        self.ctl.close()
        self.server.stop()


def _truth_labels(state: ConsoleState, names: dict[int, str], target: int | None,
                  first: tuple[int, ...]) -> list[tuple[str, np.ndarray]]:
    obs = state.obs
    assert obs is not None and obs.truth is not None
    inst = obs.truth.instances
    out = []
    for i in sorted(names):
        ys, xs = np.nonzero(inst == i)
        if not len(xs):
            continue
        z = obs.depth[ys, xs]
        ok = np.isfinite(z)
        if not ok.any():
            continue
        p = obs.camera.deproject(np.stack([xs[ok], ys[ok]], 1).astype(float), z[ok]).mean(0)
        tag = " (target)" if i == target else " (first pick)" if i in first else ""
        out.append((f"#{i} {names[i]}{tag}", p + np.array([0.0, 0.0, 0.03])))
    return out


def free_port(host: str = "127.0.0.1") -> int:
    import socket

    with socket.socket() as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])
