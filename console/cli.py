"""The ``freegrasp`` command line. Each subcommand's ``--help`` explains it."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from console import cli_args as arg
from console.cli_bench import add_bench
from console.cli_console import add_console
from console.cli_eval import add_eval
from console.cli_scenes import add_scenes
from console.cli_train import add_train
from console.terminal import printable
from scenes.errors import FreeGraspError


def _add_robot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="robot model utilities")
    s = p.add_subparsers(dest="robot_cmd", required=True)
    u = s.add_parser("urdf", help="write the combined UR5e + 2F-85 URDF (mesh paths resolve)",
                     description="Write the UR5e + Robotiq 2F-85 URDF that FreeGrasp builds from "
                     "the airo-models package, with a tcp frame between the fingertips and "
                     "absolute mesh paths, for use in other tools.")
    u.add_argument("--out", type=Path, required=True, help="output .urdf file")
    u.set_defaults(func=_cmd_robot_urdf)


def _add_annotations(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("annotations", help="operator annotations of console sessions")
    s = p.add_subparsers(dest="annotations_cmd", required=True)
    e = s.add_parser("export", help="a session's instructions and corrected answers as FreeGraspData rows",
                     description="Write the steps of a console session folder whose correct "
                     "answer is known (the operator's correct mark, or an approved step that "
                     "succeeded) as FreeGraspData parquet rows: image, sceneId, queryObjId, "
                     "annotation (the instruction), groundTruthObjIds (the answer, 0-based), "
                     "difficulty, ambiguious, split.")
    e.add_argument("session", type=Path, nargs="+",
                   help="session folder(s) (with steps.jsonl)")
    e.add_argument("--out", type=Path, required=True,
                   help="a .parquet file (the rows), or a folder: a FreeGraspData folder with "
                   "the parquet, npz_file/{sceneId}.npz instance maps of each step's image, "
                   "and sources.json (each sceneId's session and step)")
    e.add_argument("--kind", default="all", help="only steps of this kind: all, S, P, M, "
                   "'wrong target', other, 'no failure' (a reviewer's verdict first, then the "
                   "operator's annotation, then the step's own failure)")
    e.set_defaults(func=_cmd_annotations_export)


def _add_run(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="run one headless episode in simulation",
                       description="Run one episode: observe, localize, mark, reason, segment, "
                       "grasp and pick with the simulated UR5e until the target is in the blue "
                       "bin or a stop criterion fires. Prints every step; --out writes the "
                       "episode record (episode.json plus images).")
    p.add_argument("--dataset", type=Path, help="dataset folder (with --row)")
    p.add_argument("--row", type=arg.non_negative_int, help="scenario row of --dataset")
    p.add_argument("--scene", type=Path, help="a scene folder (with scene.json)")
    p.add_argument("--instruction", help="the instruction (default: the row's annotation)")
    p.add_argument("--target", type=arg.positive_int,
                   help="1-based instance id of the target, for scoring")
    p.add_argument("--stop", choices=sorted(arg.STOP_KEYS), default="SPM",
                   help="stop setting: SPM, PM or P (default SPM)")
    p.add_argument("--max-steps", type=arg.positive_int, default=8, help="step limit (default 8)")
    p.add_argument("--out", type=Path, help="folder for the episode record")
    arg.add_backend_flags(p, grasper=True)
    arg.add_call_flags(p)
    p.set_defaults(func=_cmd_run)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="freegrasp", description=__doc__ or "")
    sub = parser.add_subparsers(dest="cmd", required=True)
    add_scenes(sub)
    add_bench(sub)
    _add_robot(sub)
    add_train(sub)
    add_eval(sub)
    _add_run(sub)
    add_console(sub)
    _add_annotations(sub)
    _add_doctor(sub)
    return parser


def _add_doctor(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="which backends are usable here, and what the others need",
                       description="List every registered backend per stage: usable, or what "
                       "is missing (a package, the weights file, an API key) and what to do. "
                       "Touches no network and loads no large model. With --config, the "
                       "config's settings (base URL, key variable) are the ones checked. Ends "
                       "with one JSON line.")
    p.add_argument("--config", type=Path, default=None, metavar="TOML",
                   help="check the backends with this config's settings")
    p.set_defaults(func=_cmd_doctor)


def _cmd_doctor(a: argparse.Namespace) -> None:
    from pipeline.tools.doctor import diagnose

    statuses = diagnose(arg.backend_choice(a) if a.config else None)
    for st in statuses:
        print(printable(st.line()))
    print(json.dumps([{"stage": st.stage, "name": st.name, "usable": st.usable,
                       "problems": list(st.problems)} for st in statuses]))


def _cmd_run(a: argparse.Namespace) -> None:
    from console.run_episode import run_command

    if a.out is not None:
        arg.output_folder(a.out)
    code = run_command(a)
    if code:
        raise SystemExit(code)


def _cmd_robot_urdf(a: argparse.Namespace) -> None:
    from robots.assets import write_combined_urdf

    print(f"wrote {write_combined_urdf(a.out)}")


def _cmd_annotations_export(a: argparse.Namespace) -> None:
    from console.annotations import export_annotations, export_folder, of_kind

    keep = of_kind(a.kind) if a.kind != "all" else None
    for folder in a.session:
        if not (folder / "steps.jsonl").exists():
            raise FreeGraspError(f"{folder}: not a console session folder (no steps.jsonl)")
    if a.out.suffix.lower() == ".parquet":
        if len(a.session) != 1 or a.kind != "all":
            raise FreeGraspError("a .parquet export takes one session and every step; for "
                                 "several sessions or --kind, give --out a folder")
        arg.output_file(a.out, (".parquet",))
        r = export_annotations(a.session[0], a.out)
        where = f"{a.out}"
    else:
        arg.output_folder(a.out)
        r = export_folder(a.session, a.out, keep)
        where = f"{a.out} (freegraspdata.parquet, npz_file/, sources.json)"
    arg.warn_skipped(r.warnings)
    print(f"wrote {where}: {len(r.rows)} rows from steps {r.step_ids}; "
          f"{len(r.skipped)} steps skipped")
    for sid, why in r.skipped:
        print(f"  #{sid}: {printable(why)}")


def _moved_command(argv: Sequence[str]) -> str | None:
    """The new spelling of a command line written for an earlier release, if it is one."""
    if len(argv) >= 2 and argv[0] == "eval" and argv[1].startswith("--") \
            and argv[1] not in ("--help", "-h"):
        return ("`freegrasp eval --dataset D` is now `freegrasp eval static --dataset D --out "
                "RUN_FOLDER` (the eval commands: static, baselines, episodes, stats, report, "
                "all)")
    return None


def main(argv: Sequence[str] | None = None) -> int:
    given = list(sys.argv[1:] if argv is None else argv)
    if (moved := _moved_command(given)) is not None:
        print(f"freegrasp: error: {moved}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    args.argv = given  # for the records of the run
    try:
        args.func(args)
    except FreeGraspError as err:
        print(f"freegrasp: error: {printable(err)}", file=sys.stderr)
        return 2
    except OSError as err:  # a disk full, a folder that vanished, a permission
        print(f"freegrasp: error: {printable(arg.os_error_text(err))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
