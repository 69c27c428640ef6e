"""``freegrasp console``: the operator console, live or reviewing a recording."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from console import cli_args as arg
from scenes.errors import FreeGraspError
from scenes.limits import MAX_SCENE_OBJECTS as MAX_OBJECTS

DEMO_OBJECTS = 12
"""Objects in the console's first generated scene: enough clutter to bury a target."""


def add_console(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("console", help="start the operator web console (viser) on 127.0.0.1:8080",
                       description="Serve the viser operator console on HOST:PORT: type an "
                       "instruction, run a step, see the marks, the reasoner's decision and the "
                       "grasp candidates, approve or override, execute with the simulated UR5e + "
                       "2F-85, annotate failures. Every step is saved to the session folder "
                       "(steps.jsonl plus images). Starts with a generated scene (--seed), or a "
                       "scenario of --dataset (--row).")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=arg.port, default=8080, help="port (default 8080)")
    p.add_argument("--seed", type=arg.seed, default=0, help="seed of the first scene (default 0)")
    p.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=DEMO_OBJECTS,
                   help=f"objects in the first generated scene (default {DEMO_OBJECTS}: a "
                   "cluttered bin; the Scene panel offers 4-20 or random)")
    p.add_argument("--difficulty", choices=("any", "Easy", "Medium", "Hard"), default="Medium",
                   help="the first generated scene has a target this deep in the pile, and the "
                   "instruction box a suggested instruction for it (default Medium: one object "
                   "must come off first; any: no wish)")
    p.add_argument("--dataset", type=Path, default=None,
                   help="a dataset folder to open (our build or the real FreeGraspData)")
    p.add_argument("--row", type=arg.non_negative_int, default=None,
                   help="start with this scenario row of --dataset")
    p.add_argument("--data-root", type=Path, action="append", default=None, metavar="DIR",
                   help="a folder the Dataset panel may open datasets from (repeatable; "
                   "default: the working directory)")
    p.add_argument("--record", type=Path, default=None, metavar="DIR",
                   help="a new folder to record the live session into (default "
                   "out/sessions/YYYYmmdd-HHMMSS); a folder that already holds a session is "
                   "refused")
    p.add_argument("--session", type=Path, default=None, metavar="DIR",
                   help="review a recorded console session (a folder with steps.jsonl) "
                   "read-only: no robot controls; a path that is not one is an error")
    p.add_argument("--episode", type=Path, default=None, metavar="FILE",
                   help="review an evaluation episode read-only (OUT/episodes/rowK/episode.json "
                   "of `freegrasp eval episodes`, or its folder)")
    p.add_argument("--stop", choices=sorted(arg.STOP_KEYS), default="PM",
                   help="failure kinds that end an episode: SPM, PM or P (default PM)")
    p.add_argument("--speed", type=arg.non_negative_float, default=1.0,
                   help="execution playback: 1 = real time, 2 = twice as fast, 0 = as fast as "
                   "the simulation runs (default 1)")
    arg.add_backend_flags(p, grasper=True)
    p.add_argument("--allow-remote", action="store_true",
                   help="allow binding beyond loopback (the console moves a robot)")
    p.add_argument("--public-name", action="append", default=[], metavar="NAME",
                   help="with --allow-remote: a host name or address browsers use to reach "
                   "the console (repeatable; pages served under other names are refused)")
    p.add_argument("--token", default=None,
                   help="the secret access token browsers must bring (open "
                   "http://HOST:PORT/?token=TOKEN); with --allow-remote one is made and "
                   "printed when this is left out; on loopback none is needed unless given")
    p.add_argument("--sessions", type=Path, default=None, metavar="ROOT",
                   help="browse every recorded session under ROOT (e.g. out/sessions) "
                   "read-only: steps of all sessions filtered by failure kind, verdicts, "
                   "export of the selection")
    p.add_argument("--export-viser", type=Path, default=None, metavar="FILE",
                   help="with --session DIR (a recorded session) or --episode FILE: write the "
                   "recording's steps as a .viser file for viser's offline player, and exit")
    p.add_argument("--observers", action="store_true",
                   help="one tab holds the controls (the first to connect; when it closes, "
                   "the tab that has watched longest), the others watch without controls")
    p.set_defaults(func=_cmd_console)


def _stop_on_interrupt_and_terminate() -> None:
    """Ctrl+C (SIGINT) and SIGTERM stop the console cleanly (KeyboardInterrupt: motion
    stopped, simulation closed, exit status 130), also where the console was started in the
    background by a shell, which starts it with SIGINT ignored."""
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.default_int_handler)


def _review(a: argparse.Namespace, path: Path, t0: float) -> None:
    """``console --episode FILE`` / ``--session DIR`` of a recorded session: the read-only
    review page (:mod:`console.review`)."""
    import time

    from console.recording import open_recording, open_sessions

    # a bad path fails before the server starts
    recording = open_sessions(path) if path == a.sessions else open_recording(path)
    arg.warn_skipped(recording.warnings)
    if a.export_viser is not None:
        from console.viser_export import export_viser

        arg.output_file(a.export_viser, flag="--export-viser")
        size = export_viser(recording, a.export_viser)
        print(f"wrote {a.export_viser}: {len(recording.steps)} steps of {recording.title}, "
              f"{size / 1e3:.0f} kB", flush=True)
        return
    from console.review import ReviewApp

    app = ReviewApp(recording, a.host, a.port, a.policy)
    print(f"FreeGrasp review (read-only): {app.url}  (Ctrl+C to stop); "
          f"{len(recording.steps)} steps of {recording.title}; verdicts go to "
          f"{recording.folder / 'review.jsonl'}", flush=True)
    print(f"review ready in {time.perf_counter() - t0:.1f} s: {app.url}", flush=True)
    try:
        app.serve_forever()
    except KeyboardInterrupt:
        _exit_now(130)


def _cmd_console(a: argparse.Namespace) -> None:
    import time

    from console.access import DataRoots, check_bind, check_port_free

    t0 = time.perf_counter()
    _stop_on_interrupt_and_terminate()
    check_bind(a.host, a.allow_remote)  # before the heavy imports: a refusal is instant
    if a.export_viser is None:
        check_port_free(a.host, a.port)
    if a.public_name and not a.allow_remote:
        raise FreeGraspError("--public-name needs --allow-remote")
    from console.access import AccessPolicy, new_token

    a.policy = AccessPolicy.for_bind(a.host, a.public_name, a.token or (
        new_token() if a.allow_remote else None))
    given = [p for p in (a.episode, a.session, a.sessions) if p is not None]
    if len(given) > 1:
        raise FreeGraspError("give one recording to review: --episode, --session or "
                             "--sessions")
    review = given[0] if given else None
    if a.session is not None and not (a.session / "steps.jsonl").is_file():
        raise FreeGraspError(
            f"--session {a.session}: " + ("no such folder" if not a.session.exists() else
                                          "not a recorded console session (no steps.jsonl)")
            + "; --session reviews a recording, read-only. To record a new session into a "
            "folder of your choice, give --record DIR")
    if a.record is not None:
        if review is not None:
            raise FreeGraspError("--record DIR starts a live console; a review (--episode, "
                                 "--session, --sessions) records nothing")
        if (a.record / "steps.jsonl").exists():
            raise FreeGraspError(f"--record {a.record}: already holds a recorded session; "
                                 f"review it with --session {a.record}, or record into a new "
                                 "folder")
    if a.export_viser is not None and review is None:
        raise FreeGraspError("--export-viser FILE needs a recording: --session DIR of a "
                             "recorded session, or --episode FILE")
    if review is not None:
        if a.dataset is not None or a.row is not None:
            raise FreeGraspError("--dataset / --row start a live console; a review opens "
                                 "only its recording (leave them out)")
        _review(a, review, t0)
        return
    if a.row is not None and a.dataset is None:
        raise FreeGraspError("--row needs --dataset DIR")
    roots = DataRoots.of(a.data_root or [Path.cwd()])
    for folder in roots.roots:
        if not folder.is_dir():
            raise FreeGraspError(f"--data-root {folder}: not a folder")
    if a.dataset is not None:
        _check_row(a.dataset, a.row)
        roots = roots.with_folder(a.dataset)
    if a.record is not None:
        arg.output_folder(a.record, flag="--record")

    import logging

    from console.app import ConsoleApp
    from console.controller import Controller
    from console.session import SessionRecorder, new_session_folder
    from pipeline.backend_config import public_options

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    choice = arg.backend_choice(a)
    recorder = SessionRecorder(a.record or new_session_folder(),
                               {"backends": public_options(choice), "seed": a.seed})
    from pipeline.episode import STOP_SETTINGS

    ctl = Controller(choice, recorder, speed=a.speed, data_roots=roots,
                     stop_on=STOP_SETTINGS[a.stop])
    app = ConsoleApp(ctl, a.host, a.port, seed=a.seed, dataset=str(a.dataset or ""),
                     policy=a.policy, observers=a.observers)
    print(f"FreeGrasp console: {app.url}  (Ctrl+C to stop); session folder {recorder.folder}",
          flush=True)
    try:
        app.start(a.seed, a.objects, a.dataset, a.row,
                  None if a.difficulty == "any" else a.difficulty)
        ctl.wait()
        ok = ctl.obs is not None or ctl.image_only is not None
        print(f"console {'ready' if ok else 'started with errors'} in "
              f"{time.perf_counter() - t0:.1f} s: {app.url}", flush=True)
        ctl.wait_backends()
        print(f"backends {'warm' if ctl.pipeline is not None else 'failed (see the log)'} after "
              f"{time.perf_counter() - t0:.1f} s", flush=True)
    except BaseException:
        app.close()
        if isinstance(sys.exc_info()[1], KeyboardInterrupt):
            _exit_now(130)
        raise
    try:
        app.serve_forever()  # closes the console however it ends
    except KeyboardInterrupt:
        _exit_now(130)


def _exit_now(status: int) -> None:
    """End the process at once, once the console has closed (motion stopped, session
    written, simulation disconnected, server stopped). Finalising the interpreter while a
    daemon thread is still inside torch (a backend warm-up loading a model, which can't be
    interrupted) aborts in C++ ("terminate called without an active exception", exit
    status -6); nothing those threads hold needs saving."""
    import logging

    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _check_row(dataset: Path, row: int | None) -> None:
    """``row`` (if given) is a row of ``dataset``; else a DatasetError naming the range."""
    from scenes.freegraspdata import FreeGraspDataset

    ds = FreeGraspDataset(dataset)
    if row is not None:
        ds[row]  # raises RowOutOfRange naming the valid rows
