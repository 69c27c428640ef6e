"""``freegrasp scenes ...``: build, draw, generate and compare bin scenes and datasets."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from console import cli_args as arg
from scenes.limits import MAX_SCENE_OBJECTS as MAX_OBJECTS

CAMERA_PRESETS = ("640x480", "d415")


def add_scenes(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("scenes", help="generate, build and inspect bin scenes and datasets")
    s = p.add_subparsers(dest="scenes_cmd", required=True)

    b = s.add_parser("build", help="build a FreeGraspData-style dataset of simulated scenes",
                     description="Generate scenes until N/6 scenarios of each category (Easy, "
                     "Medium, Hard, without and with ambiguity) are found, three instructions "
                     "each. Resumes an interrupted build in the same --out folder.")
    b.add_argument("--out", type=Path, required=True, help="dataset folder (created)")
    b.add_argument("--scenarios", type=arg.positive_int, default=300,
                   help="number of scenarios (default 300)")
    b.add_argument("--seed", type=arg.seed, default=0, help="build seed >= 0 (default 0)")
    b.add_argument("--workers", type=arg.workers, default=1,
                   help="worker processes, at most the CPU count (default 1)")
    b.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="build on a Ray cluster instead (auto, ray://HEAD:10001, or local; "
                   "needs the ray extra and --out on a file system the nodes share); the same "
                   "build as a local one")
    b.set_defaults(func=_cmd_build)

    sh = s.add_parser("show", help="draw a scene: outlines and ids beside its occlusion graph",
                      description="Draw scene SCENE_ID of dataset DIR (ours, real FreeGraspData "
                      "with its npz_file/, or a MetaGraspNetV2 folder) to a PNG.")
    sh.add_argument("dir", type=Path, help="dataset folder")
    sh.add_argument("scene_id", type=arg.non_negative_int, help="scene id")
    sh.add_argument("--out", type=Path, required=True, help="output PNG")
    sh.add_argument("--target", type=arg.positive_int, default=None,
                    help="1-based object id to highlight (default: the scene's first scenario target)")
    sh.add_argument("--view", default="0", help="viewpoint (default 0)")
    sh.set_defaults(func=_cmd_show)

    g = s.add_parser("generate", help="generate one scene by seed and write its folder",
                     description="Generate and settle one scene and write it as MetaGraspNetV2 "
                     "viewpoint files plus scene.json into OUT/scene{SEED}.")
    g.add_argument("--seed", type=arg.seed, default=0, help="scene seed >= 0 (default 0)")
    g.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=None,
                   help="number of objects (default: random 4-20)")
    g.add_argument("--out", type=Path, required=True, help="folder to write scene{SEED} into")
    g.add_argument("--camera", default="640x480", choices=CAMERA_PRESETS,
                   help="camera preset (default 640x480)")
    g.set_defaults(func=_cmd_generate)

    c = s.add_parser("compare", help="which scenes of two builds settled otherwise",
                     description="Compare two builds scene by scene by the digests of their "
                     "settled object poses (dataset.json's scene_digests; positions rounded "
                     "to 1 mm): lists the scenes that differ and, where both folders hold the "
                     "scene, how far its objects moved. A or B may be a build's dataset.json "
                     "alone, e.g. one copied from another machine.")
    c.add_argument("a", type=Path, help="build folder or its dataset.json")
    c.add_argument("b", type=Path, help="build folder or its dataset.json")
    c.set_defaults(func=_cmd_compare)


def _cmd_build(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from scenes.dataset_build import build_dataset

    arg.output_folder(a.out)
    bar = ProgressPrinter("building")
    r = build_dataset(a.out, a.scenarios, seed=a.seed, workers=a.workers, progress=bar.line,
                      ray=a.ray)
    bar.close()
    print(f"{a.out}: {r.scenarios} scenarios ({r.scenarios * 3} rows) from {r.scenes} scenes "
          f"({r.resumed} resumed, {r.failed} failed) in {r.seconds:.1f} s")
    for name, n in r.counts.items():
        print(f"  {name:28s} {n}")


def _cmd_compare(a: argparse.Namespace) -> None:
    from scenes.pose_digest import ROUND_MM, compare_builds

    r = compare_builds(a.a, a.b)
    print(f"{r.common} scenes in both builds, {len(r.differ)} settled otherwise"
          + (f"; {len(r.only_a)} only in {a.a}" if r.only_a else "")
          + (f"; {len(r.only_b)} only in {a.b}" if r.only_b else ""))
    for d in r.differ:
        moved = (f": {d.moved} of {d.objects} objects moved more than {ROUND_MM:g} mm, the farthest "
                 f"{d.max_mm:.1f} mm" if d.max_mm is not None else
                 " (the scene files are not in both folders)")
        print(f"  scene {d.scene_id}{moved}")
    print(json.dumps(r.to_json()))


def _cmd_show(a: argparse.Namespace) -> None:
    from scenes.show_dataset import show_scene

    arg.output_file(a.out, (".png",))
    path = show_scene(a.dir, a.scene_id, a.out, target=a.target, view=a.view)
    print(f"wrote {path}")


def _cmd_generate(a: argparse.Namespace) -> None:
    from scenes.camera import Intrinsics
    from scenes.generate import generate_scene
    from scenes.scene_store import write_scene_folder
    from scenes.views import default_camera, observe

    arg.output_folder(a.out)
    scene = generate_scene(a.seed, n_objects=a.objects)
    view = observe(scene, default_camera(scene.workcell, Intrinsics.preset(a.camera)))
    folder = write_scene_folder(a.out, a.seed, scene, [view])
    g = view.graph
    print(f"wrote {folder}: {len(scene.objects)} objects, {len(g.edges())} occlusion edges, "
          f"free {g.free_objects()}")
