"""``freegrasp bench console``: the console's latencies against a live server.

Starts the console (embedded backends, a generated scene) on a free port and drives it the
way the panels do, timing with the app's own records of when each GUI update was queued
for the browsers:

* ``decision_shown_s``: 'Run step' pressed -> decision, marked image, marks and grasps
  pushed to the GUI (median over ``repeats``; target 1 s);
* ``approve_to_motion_s``: 'Approve' in run-to-target mode -> the first joint state that
  differs from the start (planning included);
* ``animation_hz``: robot-model updates per wall-clock second from the first to the last
  update of that pick (target 30), planning pauses included; ``animation_hz_moving`` the
  same without the pauses longer than 0.2 s (``animation_pauses_s``);
* ``rss_mb`` / ``peak_rss_mb``: the server process's resident memory, from
  ``/proc/self/status`` (target under 2 GB);
* ``bytes_run_step`` / ``bytes_approve_execute``: what the server queued for the browsers
  during one Run step and one approved-and-executed pick (:mod:`console.traffic`);
* ``new_tab_bytes``: the state a tab opened after the pick is sent; ``new_tab_s`` /
  ``new_tab_rendered_s``: how long headless Chromium (software WebGL) takes to receive it
  and to render it, beside the same for a console sending the robot's full meshes
  (``full_meshes_tab_*``, the peer).
"""

from __future__ import annotations

import itertools
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from console.traffic import ByteMeter, new_tab_seconds, state_bytes


def _proc_status_mb(key: str) -> float:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _first_after(events: Any, name: str, t: float) -> float | None:
    return next((s for n, s in list(events) if n == name and s >= t), None)


EASY = ("cup", "rubik's cube", "sponge", "toy block", "dice", "mug", "water bottle", "spoon",
        "book", "juice box", "soda can", "tape roll", "bowl", "eraser", "lego brick")
"""Classes tried first when the bench chooses its instruction (graspable, distinctive)."""


def auto_instructions(obs: Any) -> list[str]:
    """'the {class}' of each free object whose class is unique in the scene, best first (an
    easy class and a large visible area first), from the simulator's truth."""
    t = obs.truth
    names = t.scene.class_names
    free = [i for i in t.graph.free_objects()
            if list(names.values()).count(names.get(i, "")) == 1]
    if not free:
        free = list(t.graph.free_objects()) or list(names)

    def rank(i: int) -> tuple[int, int]:
        n = names.get(i, "")
        return (EASY.index(n) if n in EASY else len(EASY), -t.modal_area(i))

    return [f"the {names[i]}" for i in sorted(free, key=rank)]


def _new_tab(app: Any, ctl: Any, browser: bool = True) -> dict[str, Any]:
    """What a tab opened now is sent and (``browser``) how long it takes to show it; the same
    for a second app on the same controller that sends the robot's full meshes (the peer)."""
    from console.app import ConsoleApp
    from console.observers import ALL_CHANGES

    out: dict[str, Any] = {}
    out["new_tab_messages"], out["new_tab_bytes"] = state_bytes(app.server)
    if not browser:
        out["new_tab_why"] = "--no-browser"
        return out
    tab = new_tab_seconds(app.url)
    out["new_tab_s"], out["new_tab_rendered_s"] = tab.get("seconds"), tab.get("rendered_s")
    if tab.get("seconds") is None:
        out["new_tab_why"] = tab.get("why")
        return out
    full = ConsoleApp(ctl, port=0, robot_keep=1.0)
    try:
        full.update(ctl.state, ALL_CHANGES)  # draw the same scene in it
        _, out["full_meshes_tab_bytes"] = state_bytes(full.server)
        peer = new_tab_seconds(full.url)
        out["full_meshes_tab_s"] = peer.get("seconds")
        out["full_meshes_tab_rendered_s"] = peer.get("rendered_s")
    finally:
        ctl.views.remove(full)
        full.server.stop()
    return out


def bench_console(seed: int = 4, n_objects: int | None = 12, instruction: str | None = None,
                  repeats: int = 5, speed: float = 1.0, new_tab: bool = True) -> dict[str, Any]:
    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder
    from pipeline.backends import BackendChoice

    out: dict[str, Any] = {"seed": seed, "objects": n_objects, "instruction": instruction,
                           "speed": speed}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        ctl = Controller(BackendChoice(), SessionRecorder(Path(tmp) / "session"), speed=speed)
        app = ConsoleApp(ctl, port=0, seed=seed)
        out["server_up_s"] = time.perf_counter() - t0
        try:
            app.start(seed, n_objects)
            ctl.wait()
            out["ready_s"] = time.perf_counter() - t0
            ctl.wait_backends()
            out["backends_ready_s"] = time.perf_counter() - t0
            if ctl.obs is None:
                raise RuntimeError("the console did not start: see the log")
            out["backends"] = ctl.pipeline.backends if ctl.pipeline else {}
            if not instruction:
                # the first candidate the grasper finds a grasp on (the bench times a pick)
                for instruction in auto_instructions(ctl.obs)[:4]:
                    app.instruction.text.value = instruction
                    app.instruction.on_run_step()
                    ctl.wait()
                    if ctl.proposal is not None and ctl.proposal.grasps:
                        break
                out["instruction"] = instruction
            app.instruction.text.value = instruction
            shown = []
            for k in range(max(1, repeats)):
                t = time.perf_counter()
                with ByteMeter(app.server) as meter:
                    app.instruction.on_run_step()
                    ctl.wait()
                if k == 0:
                    out["bytes_run_step"] = meter.bytes
                s = _first_after(app.shown, "proposal", t)
                if s is not None:
                    shown.append(s - t)
            out["decision_shown_s"] = statistics.median(shown) if shown else None
            out["decision_shown_max_s"] = max(shown) if shown else None
            p = ctl.proposal
            out["decision"] = None if p is None else {
                "mark": p.decision.mark_id, "class": p.decision.class_name,
                "status": p.decision.status, "grasps": len(p.grasps),
                "pipeline_s": round(p.times.decision, 3)}
            # run to target: the approval executes at once
            app.instruction.on_run_to_target()
            ctl.wait()
            n0 = app.robot.updates if app.robot else 0
            t = time.perf_counter()
            with ByteMeter(app.server) as meter:
                ctl.approve()
                ctl.wait()
            out["bytes_approve_execute"] = meter.bytes
            out["messages_approve_execute"] = meter.messages
            motion = _first_after(ctl.timeline, "first_motion", t)
            out["approve_to_motion_s"] = None if motion is None else motion - t
            times = [s for s in (app.robot.times if app.robot else []) if s >= t]
            out["animation_hz"] = (len(times) - 1) / (times[-1] - times[0]) \
                if len(times) >= 2 else 0.0
            gaps = [b - a for a, b in itertools.pairwise(times)]
            moving = [g for g in gaps if g < 0.2]  # planning pauses left out
            out["animation_hz_moving"] = len(moving) / sum(moving) if moving else 0.0
            out["animation_pauses_s"] = sum(g for g in gaps if g >= 0.2)
            out["animation_updates"] = (app.robot.updates - n0) if app.robot else 0
            r = ctl.last_pick
            out["pick"] = None if r is None else {
                "held": r.held, "placed": r.placed, "failure": r.failure, "reason": r.reason,
                "sim_s": round(getattr(r, "sim_seconds", 0.0), 2),
                "wall_s": round(getattr(r, "wall_seconds", 0.0), 2)}
            out["rss_mb"] = _proc_status_mb("VmRSS")
            out["peak_rss_mb"] = _proc_status_mb("VmHWM")
            out.update(_new_tab(app, ctl, browser=new_tab))
        finally:
            app.close()
    out["targets"] = {
        "decision_shown_under_1s": out.get("decision_shown_s") is not None
        and out["decision_shown_s"] < 1.0,
        "animation_at_least_30hz": out.get("animation_hz", 0.0) >= 30.0,
        "rss_under_2gb": out.get("peak_rss_mb", 1e9) < 2048.0}
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}


def _kb(n: Any) -> str:
    return f"{n / 1e3:.0f} kB" if isinstance(n, (int, float)) else str(n)


def format_bench(r: dict[str, Any]) -> str:
    def f(key: str, unit: str) -> str:
        v = r.get(key)
        return f"{v:.3f} {unit}" if isinstance(v, float) else str(v)

    t = r.get("targets", {})
    ok = {True: "ok", False: "MISSED"}
    lines = [
        f"console bench: scene seed {r['seed']} ({r['objects']} objects), "
        f"instruction {r['instruction']!r}, playback speed {r['speed']}",
        f"  server up              {f('server_up_s', 's')}",
        f"  ready (scene shown)    {f('ready_s', 's')}",
        f"  backends warm          {f('backends_ready_s', 's')}",
        f"  Run step -> decision   {f('decision_shown_s', 's')} median, "
        f"{f('decision_shown_max_s', 's')} max  [{ok[t.get('decision_shown_under_1s', False)]}]",
        f"  Approve -> arm moves   {f('approve_to_motion_s', 's')}",
        f"  animation              {f('animation_hz', 'Hz')} ({r.get('animation_updates')} "
        f"updates; {f('animation_hz_moving', 'Hz')} while moving, "
        f"{f('animation_pauses_s', 's')} of planning pauses)  "
        f"[{ok[t.get('animation_at_least_30hz', False)]}]",
        f"  memory                 {f('rss_mb', 'MB')} resident, {f('peak_rss_mb', 'MB')} peak  "
        f"[{ok[t.get('rss_under_2gb', False)]}]",
        f"  pick                   {r.get('pick')}",
        f"  sent per step          Run step {_kb(r.get('bytes_run_step'))}, Approve + execute "
        f"{_kb(r.get('bytes_approve_execute'))} ({r.get('messages_approve_execute')} messages)",
    ]
    if r.get("new_tab_bytes") is not None:
        line = (f"  a new tab              {_kb(r['new_tab_bytes'])} of state, received in "
                f"{f('new_tab_s', 's')}, shown in {f('new_tab_rendered_s', 's')} (software WebGL)")
        if r.get("full_meshes_tab_bytes"):
            ratio = r["full_meshes_tab_bytes"] / max(r["new_tab_bytes"], 1)
            line += (f"; with the robot's full meshes {_kb(r['full_meshes_tab_bytes'])}, "
                     f"{f('full_meshes_tab_s', 's')} / {f('full_meshes_tab_rendered_s', 's')} "
                     f"({ratio:.1f}x the bytes)")
        elif r.get("new_tab_why"):
            line += f"; no browser timing: {r['new_tab_why']}"
        lines.append(line)
    return "\n".join(lines)
