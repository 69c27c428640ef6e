"""The ``freegrasp`` command line. Each subcommand's ``--help`` explains it."""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from console import cli_args as arg
from console.cli_eval import add_eval
from console.terminal import printable
from scenes.errors import FreeGraspError
from scenes.limits import MAX_SCENE_OBJECTS as MAX_OBJECTS

STOP_KEYS = ("SPM", "PM", "P")
FUZZ_TARGETS = ("scene.json", "instruction", "recordings")  # pipeline.fuzz's, and ours
GRASP_PLACEMENTS = ("centre", "wall", "corner")  # pipeline.bench_grasp.PLACEMENTS, unimported
CAMERA_PRESETS = ("640x480", "d415")
FREEZE_WORDS = {"idle": "until something comes near or moves under them",
                "away": "while the arm is out of the bin", "off": "never"}
FREEZE_MODES = tuple(FREEZE_WORDS)  # robots.pick_config.FREEZE_MODES, without importing robots


DEMO_OBJECTS = 12
"""Objects in the console's first generated scene: enough clutter to bury a target."""


def _add_scenes(sub: argparse._SubParsersAction) -> None:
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


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="benchmarks; each ends with one JSON line of its figures")
    s = p.add_subparsers(dest="bench_cmd", required=True)
    b = s.add_parser("scenes", help="seconds per scene (settle, render, ground truth) and dataset build time",
                     description="Time scene generation stages (physics settle, render, ground "
                     "truth) at 640x480, then a full dataset build in a temporary folder.")
    b.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=10,
                   help="objects per timed scene (default 10)")
    b.add_argument("--scenes", type=arg.positive_int, default=10, help="timed scenes (default 10)")
    b.add_argument("--dataset-scenarios", type=arg.non_negative_int, default=300,
                   help="scenarios of the timed dataset build (0 skips it)")
    b.add_argument("--workers", type=arg.workers, default=min(2, os.cpu_count() or 1),
                   help="worker processes of the dataset build (default 2)")
    b.set_defaults(func=_cmd_bench_scenes)
    st = s.add_parser("step", help="seconds per decision step with the embedded backends",
                      description="Median seconds per decision step (localize + mark + recognize "
                      "+ reason + segment + grasp) at 640x480 over generated full bins, with the "
                      "oracle and the depth localizer and the other default (truth-free) "
                      "backends, the per-stage split, grasp estimation alone on 20 000 points, "
                      "and the peak memory of the process.")
    st.add_argument("--scenes", type=arg.positive_int, default=10,
                    help="scenes per localizer (default 10)")
    st.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=20,
                    help="objects per scene (default 20: a full bin)")
    st.set_defaults(func=_cmd_bench_step)
    pk = s.add_parser("pick", help="the arm alone: pick-and-place success per catalog class "
                      "with grasps through the object's TRUE centre (not our grasper)",
                      description="For every catalog class alone in the red bin, a top-down "
                      "grasp through its true centre of mass (simulator truth, not perception "
                      "or the grasp estimator: this measures the arm, gripper and executor "
                      "only), picked and placed over several seeds: success rate per class and "
                      "wall seconds per simulated second of a full cycle.")
    pk.add_argument("--seeds", type=arg.positive_int, default=20, help="seeds per class (default 20)")
    pk.add_argument("--classes", nargs="*", default=None, help="classes to run (default: all)")
    pk.set_defaults(func=_cmd_bench_pick)
    gr = s.add_parser("grasp", help="our grasper on every catalog class alone in the bin, at "
                      "its centre, against a wall, in a corner: pick success and why not",
                      description="For every catalog class alone in the red bin (centre, "
                      "against a wall, in a corner), the default perception and grasper "
                      "(no truth) plan the grasp and the simulated arm executes it: "
                      "success per class and placement, the episodes without a candidate and "
                      "what removed their candidates (the grasp funnel), seconds per grasp "
                      "estimate; then one JSON line.")
    gr.add_argument("--seeds", type=arg.positive_int, default=20,
                    help="seeds per class and placement (default 20)")
    gr.add_argument("--first-seed", type=arg.seed, default=0,
                    help="the first of the --seeds seeds (default 0)")
    gr.add_argument("--classes", nargs="*", default=None, help="classes to run (default: all)")
    gr.add_argument("--placements", nargs="+", choices=GRASP_PLACEMENTS,
                    default=list(GRASP_PLACEMENTS), help="where the object lies (default all)")
    gr.add_argument("--workers", type=arg.workers, default=None,
                    help="processes (default: one per core)")
    graspers, default_grasper = _graspers()
    gr.add_argument("--grasper", choices=graspers, default=default_grasper,
                    help=f"the grasp backend to measure (default {default_grasper}, the "
                    "pipeline's)")
    gr.add_argument("--pushes", type=arg.non_negative_int, default=None,
                    help="times an object without a grasp is dragged into the open and "
                    "looked at again (default: the episode engine's, 1; 0: never)")
    gr.set_defaults(func=_cmd_bench_grasp)
    cl = s.add_parser("clutter", help="picks of free objects in bins of 4, 10 and 20 objects: speed and success",
                      description="In generated bins of each size, episodes of picks of free "
                      "objects (oracle points, watershed mask, antipodal grasps, the simulated "
                      "UR5e): success rate, wall seconds per simulated second, the split of the "
                      "wall time (physics, waking frozen objects, planning, checks) and the "
                      "wall time of each episode, then one JSON line.")
    cl.add_argument("--sizes", type=arg.int_in(1, MAX_OBJECTS, "objects"), nargs="+",
                    default=[4, 10, 20], help="objects per bin (default 4 10 20)")
    cl.add_argument("--scenes", type=arg.positive_int, default=3, help="scenes per size (default 3)")
    cl.add_argument("--picks", type=arg.positive_int, default=3,
                    help="picks per scene, one episode (default 3)")
    cl.add_argument("--seed", type=arg.seed, default=0, help="seed of the scenes (default 0)")
    cl.add_argument("--freeze", choices=FREEZE_MODES, default="idle",
                    help="objects at rest made static: 'idle' (default) until something comes "
                    "near or moves under them, 'away' only while the arm is out of the bin, "
                    "'off' never (to compare)")
    cl.set_defaults(func=_cmd_bench_clutter)
    ik = s.add_parser("ik", help="our IK vs PyBullet's calculateInverseKinematics on the same poses",
                      description="Solve the same reachable UR5e TCP poses with our pinocchio IK "
                      "and with PyBullet's calculateInverseKinematics; print median time per "
                      "solve, success rate and errors of both, and their ratio.")
    ik.add_argument("--poses", type=arg.positive_int, default=1000,
                    help="number of target poses (default 1000)")
    ik.add_argument("--seed", type=arg.seed, default=0, help="seed of the pose sampler (default 0)")
    ik.set_defaults(func=_cmd_bench_ik)
    gr = s.add_parser("grounding", help="grounding on the hand-written, held-out instructions",
                      description="Regenerate the scenes of pipeline/data/"
                      "handwritten_instructions.json (106 instructions a person wrote looking at "
                      "rendered scenes), perceive and decide with the chosen backends, and count "
                      "the instructions whose believed target is the intended object. Prints "
                      "the misses, a warning for every scene that settles away from the "
                      "positions recorded in pipeline/data/handwritten_settled.json, then one "
                      "JSON line.")
    gr.add_argument("--record-settled", action="store_true",
                    help="instead, record where the scenes' objects settle on this machine "
                    "(after checking the instructions still hold on their images), then exit")
    arg.add_backend_flags(gr)
    gr.set_defaults(func=_cmd_bench_grounding)
    lo = s.add_parser("localize", help="how a localizer marks full bins: objects marked once, "
                      "twice, merged or missed",
                      description="Perceive generated bins (seeds SEED, SEED+1, ...) with the "
                      "chosen localizer and, beside it, the oracle points, the other backends "
                      "the defaults; judge each object against the simulator's truth: marked "
                      "once, split (two or more marks), merged (in another mark's region), "
                      "missed; and whether the recognizer names a once-marked object right "
                      "('usable'). By visibility and by class; then one JSON line. Its scenes "
                      "are not those of the hand-written grounding set, which is never tuned on.")
    lo.add_argument("--localizer", choices=("depth", "oracle"), default="depth",
                    help="localizer to judge (default depth)")
    lo.add_argument("--scenes", type=arg.positive_int, default=20, help="bins (default 20)")
    lo.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=20,
                    help="objects per bin (default 20: full bins)")
    lo.add_argument("--seed", type=arg.seed, default=9000, help="seed of the first bin (default 9000)")
    lo.add_argument("--dataset", type=Path, default=None, metavar="DIR",
                    help="judge the stored views of this build of ours (freegrasp scenes "
                    "build), --scenes of them spread over its scenes, instead of generated "
                    "bins (--seed and --objects are then unused): its ambiguous scenarios "
                    "put objects of one class side by side")
    lo.add_argument("--config", type=Path, default=None, metavar="TOML",
                    help="backend settings from a TOML file (see README, 'Model backends'): "
                    "its [localizer] table (e.g. [localizer.merge]) goes to the judged "
                    "localizer, its other stages' backends and settings to both")
    lo.set_defaults(func=_cmd_bench_localize)
    fz = s.add_parser("fuzz", help="property-based fuzz: scene.json files, instructions, "
                      "recordings",
                      description="Generate many scene.json documents (a valid scene with one "
                      "field damaged, or any JSON), many instructions (any Unicode, escapes, "
                      "phrases of catalog words) and many recordings (a real session or episode "
                      "with damaged lines and hostile file names, a secret planted beside it) "
                      "with hypothesis; each must give a result or a typed error, never a "
                      "traceback, and a recording nothing from outside its folder. Prints the "
                      "outcome counts and the time per input.")
    fz.add_argument("--examples", type=arg.positive_int, default=10_000,
                    help="inputs per target (default 10000)")
    fz.add_argument("--seed", type=arg.seed, default=0, help="hypothesis seed (default 0)")
    fz.add_argument("--targets", nargs="+", choices=FUZZ_TARGETS, default=list(FUZZ_TARGETS),
                    help=f"what to fuzz (default all: {', '.join(FUZZ_TARGETS)})")
    fz.set_defaults(func=_cmd_bench_fuzz)
    c = s.add_parser("console", help="console latencies: decision shown, first motion, animation rate, memory",
                     description="Start the console on a free port with the embedded backends and "
                     "time, against the live server: 'Run step' until the decision is shown, "
                     "'Approve' (run to target) until the arm first moves, robot animation "
                     "updates per second during the pick, the server's resident memory, the "
                     "bytes sent per step, and (headless Chromium) how long a new tab takes to "
                     "receive and show the scene, beside a console sending the robot's full "
                     "meshes.")
    c.add_argument("--seed", type=arg.seed, default=4, help="scene seed (default 4)")
    c.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=12,
                   help="objects in the scene (default 12, the console's own)")
    c.add_argument("--instruction", default=None,
                   help="instruction (default: 'the <class>' of a free, unambiguous object)")
    c.add_argument("--repeats", type=arg.positive_int, default=5,
                   help="timed 'Run step' clicks (default 5)")
    c.add_argument("--no-browser", action="store_true",
                   help="skip the new-tab timing (it needs Chromium and Playwright)")
    c.set_defaults(func=_cmd_bench_console)


def _add_robot(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("robot", help="robot model utilities")
    s = p.add_subparsers(dest="robot_cmd", required=True)
    u = s.add_parser("urdf", help="write the combined UR5e + 2F-85 URDF (mesh paths resolve)",
                     description="Write the UR5e + Robotiq 2F-85 URDF that FreeGrasp builds from "
                     "the airo-models package, with a tcp frame between the fingertips and "
                     "absolute mesh paths, for use in other tools.")
    u.add_argument("--out", type=Path, required=True, help="output .urdf file")
    u.set_defaults(func=_cmd_robot_urdf)


def _add_console(sub: argparse._SubParsersAction) -> None:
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
    p.add_argument("--stop", choices=sorted(STOP_KEYS), default="PM",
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
    p.add_argument("--stop", choices=sorted(STOP_KEYS), default="SPM",
                   help="stop setting: SPM, PM or P (default SPM)")
    p.add_argument("--max-steps", type=arg.positive_int, default=8, help="step limit (default 8)")
    p.add_argument("--out", type=Path, help="folder for the episode record")
    arg.add_backend_flags(p, grasper=True)
    arg.add_call_flags(p)
    p.set_defaults(func=_cmd_run)


def _add_train(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the embedded models")
    s = p.add_subparsers(dest="train_cmd", required=True)
    r = s.add_parser("recognizer", help="train the mark recognizer (class + colour CNN) on our renders",
                     description="Render training scenes (a seed stream no dataset build uses), "
                     "cut a crop per mark (oracle points with watershed regions, depth-localizer "
                     "segments, true masks), train the recognizer CNN on CPU, calibrate it on "
                     "held-out scenes and write recognizer.safetensors, report.json, "
                     "confusion.png and MODEL_CARD.md to --out. The shipped model lives in "
                     "pipeline/recognize/weights. Reproducible from --seed. A run stopped part way "
                     "resumes from its last finished epoch (--out/checkpoint.pt) when run again "
                     "with the same --out and settings.")
    r.add_argument("--out", type=Path, required=True, help="folder for the weights and report")
    r.add_argument("--scenes", type=arg.positive_int, default=2000,
                   help="training scenes to render (default 2000)")
    r.add_argument("--seed", type=arg.seed, default=0, help="seed (default 0)")
    r.add_argument("--epochs", type=arg.positive_int, default=30, help="epochs (default 30)")
    r.add_argument("--workers", type=arg.workers, default=min(2, os.cpu_count() or 1),
                   help="rendering processes (default 2)")
    r.add_argument("--data", type=Path, default=Path("out/recognizer-data"),
                   help="cache of rendered crops, reused by a rerun (default out/recognizer-data)")
    r.add_argument("--lr", type=arg.positive_float, default=None,
                   help="peak learning rate of the one-cycle schedule (default 0.003)")
    r.add_argument("--init", type=Path, default=None,
                   help="fine-tune: start from this recognizer.safetensors instead of a random "
                        "initialisation; it must have been trained with the same --scenes and "
                        "--seed (so the same scenes stay held out) or with another --seed "
                        "(whose scenes it never saw)")
    r.add_argument("--add-seed", type=arg.seed, action="append", default=[], metavar="SEED",
                   help="also train on --scenes scenes of this seed (repeatable); each seed "
                        "keeps the held-out scenes a run on it alone keeps, its crops cached "
                        "in --data as that run's are")
    r.add_argument("--views", type=int, choices=(1, 2, 4), default=2,
                   help="test-time views the recognizer averages its outputs over: 1 the crop, "
                        "2 it and its half turn, 4 its quarter turns; calibration and the "
                        "held-out report use the same (default 2)")
    r.add_argument("--calibrate-only", action="store_true",
                   help="do not train: calibrate the weights already in --out again on the "
                        "cached crops of --scenes/--seed/--add-seed (temperature, unseen-object "
                        "tests, held-out report), with --views; the other settings are read from "
                        "--out/report.json; with --init, the file they were fine-tuned from "
                        "is scored on the same test crops")
    r.set_defaults(func=_cmd_train_recognizer)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="freegrasp", description=__doc__ or "")
    sub = parser.add_subparsers(dest="cmd", required=True)
    _add_scenes(sub)
    _add_bench(sub)
    _add_robot(sub)
    _add_train(sub)
    add_eval(sub)
    _add_run(sub)
    _add_console(sub)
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
    from pipeline.doctor import diagnose

    statuses = diagnose(arg.backend_choice(a) if a.config else None)
    for st in statuses:
        print(printable(st.line()))
    print(json.dumps([{"stage": st.stage, "name": st.name, "usable": st.usable,
                       "problems": list(st.problems)} for st in statuses]))


# ----------------------------------------------------------------------------- commands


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


def _cmd_run(a: argparse.Namespace) -> None:
    from console.run_episode import run_command

    if a.out is not None:
        arg.output_folder(a.out)
    code = run_command(a)
    if code:
        raise SystemExit(code)


def _cmd_bench_scenes(a: argparse.Namespace) -> None:
    from scenes.bench import bench_scenes

    r = bench_scenes(a.scenes, a.objects, a.dataset_scenarios, a.workers)
    print(f"scene with {r['objects']} objects at {r['resolution']} (median of {r['scenes']}):")
    for k in ("settle_s", "render_s", "ground_truth_s", "scene_s", "scene_max_s"):
        print(f"  {k:16s} {r[k]:.3f}")
    if "dataset_build_s" in r:
        print(f"dataset of {r['dataset_scenarios']} scenarios ({r['dataset_scenes']} scenes, "
              f"{r['dataset_workers']} workers): {r['dataset_build_s']:.1f} s")
    print(json.dumps(r))


def _cmd_bench_step(a: argparse.Namespace) -> None:
    from pipeline.bench import STAGES, bench_all

    r = bench_all(a.scenes, a.objects)
    for loc in ("oracle", "depth"):
        split = " ".join(f"{s} {r[f'{loc}_{s}_s']:.3f}" for s in STAGES)
        print(f"{loc:6s} localizer, {a.objects} objects ({r[f'{loc}_marks']:.0f} marks): step "
              f"{r[f'{loc}_step_s']:.3f} s (median of {r[f'{loc}_steps']}) = {split}; "
              f"start-up {r[f'{loc}_startup_s']:.1f} s")
    print(f"grasp estimation on 20 000 points: {r['grasp_20k_points_s']:.3f} s "
          "(the paper's GraspNet on a GPU: 0.10 s)")
    print(f"peak memory: {r['peak_rss_mb']:.0f} MB")
    print(json.dumps(r))


def _graspers() -> tuple[tuple[str, ...], str]:
    """The grasp backends' names and the pipeline's default one (the registry is light)."""
    from pipeline.backends import REGISTRY, BackendChoice

    return tuple(REGISTRY["grasper"]), BackendChoice().grasper


def _cmd_bench_grasp(a: argparse.Namespace) -> None:
    from pipeline.bench_grasp import bench_grasp

    r = bench_grasp(range(a.first_seed, a.first_seed + a.seeds), a.classes, a.placements,
                    a.workers, progress=True, grasper=a.grasper, pushes=a.pushes)
    print(f"grasper {r['grasper']}, every class alone in the bin, {r['seeds']} seeds per class and "
          f"placement, {r['workers']} workers")
    print(f"{'class':<18}" + "".join(f" {p:>14}" for p in r["placements"]))
    for name, per in r["classes"].items():
        print(f"{name:<18}" + "".join(
            f" {per[p]['success']:>6.2f} ({per[p]['no_candidate']:>2} nc)" for p in r["placements"]))
    print(f"success {r['success']:.3f} (" + ", ".join(
        f"{p} {v:.3f}" for p, v in r["success_by_placement"].items()) + f"); no candidate "
          f"{r['no_candidate_rate']:.3f}; weakest class {r['min_class_success']:.2f}; "
          f"{r['leaning_successes']} picks with a leaning grasp, {r['pushed_successes']} after "
          f"a push ({r['pushes']} pushes); grasp estimate "
          f"{r['estimate_s_median'] * 1000:.0f} ms median; {r['bench_wall_s']:.0f} s")
    print(json.dumps(r))


def _cmd_bench_pick(a: argparse.Namespace) -> None:
    from robots.bench_pick import main_bench_pick

    main_bench_pick(seeds=a.seeds, classes=a.classes)


def _cmd_train_recognizer(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from pipeline.recognize.train import TrainConfig, recalibrate_command, train_command

    arg.output_folder(a.out)
    arg.output_folder(a.data, flag="--data")
    from pipeline.recognize.weights import file_sha256

    config = TrainConfig(scenes=a.scenes, seed=a.seed, epochs=a.epochs, workers=a.workers,
                         views=a.views, add_seeds=tuple(a.add_seed),
                         **({"lr": a.lr} if a.lr is not None else {}),
                         init=str(a.init) if a.init else "")
    if a.calibrate_only:  # keeps the trained run's settings (report.json); --init is scored
        r = recalibrate_command(a.out, config, a.data)
        print(f"recalibrated {a.out} with {r.config.views} view(s): held-out top-1 classes "
              f"{r.class_top1:.3f}, colours "
              f"{r.colour_top1:.3f}; unseen-object tests flag "
              f"{100 * r.unknown_rate_held_out:.1f} % of held-out crops")
        if r.init_test:
            print(f"the weights fine-tuned from, on the same test crops: classes "
                  f"{r.init_test['class_top1']:.3f}, colours {r.init_test['colour_top1']:.3f}")
        return
    if a.init and a.init.is_file():
        config = replace(config, init_sha256=file_sha256(a.init))
    command = (f"freegrasp train recognizer --out {a.out} --scenes {a.scenes} --seed {a.seed} "
               + "".join(f"--add-seed {s} " for s in a.add_seed)
               + f"--epochs {a.epochs}" + (f" --lr {a.lr:g}" if a.lr is not None else "")
               + (f" --init {a.init}" if a.init else "")
               + (f" --views {a.views}" if a.views != TrainConfig.views else ""))
    scenes_bar, epochs_bar = ProgressPrinter("rendering"), ProgressPrinter("training")
    r = train_command(a.out, config, a.data, scenes_bar, epochs_bar, command)
    scenes_bar.close()
    epochs_bar.close()
    print(f"held-out top-1: classes {r.class_top1:.3f}, colours {r.colour_top1:.3f} "
          f"({r.crops['test']} test crops from {r.crops['held_out_scenes']} held-out scenes)"
          + (f"; before fine-tuning {r.init_test['class_top1']:.3f}, "
             f"{r.init_test['colour_top1']:.3f}" if r.init_test else "") + "; "
          f"data {r.seconds.get('data', 0):.0f} s, training {r.seconds['train']:.0f} s")
    print(f"wrote {a.out}/recognizer.safetensors, report.json, confusion.png, MODEL_CARD.md")


def _cmd_bench_grounding(a: argparse.Namespace) -> None:
    from pipeline.handwritten import SETTLED, grounding_report, load_handwritten, record_settled

    if a.record_settled:
        print(f"recorded the settled positions of the set's scenes in {record_settled()}")
        return
    r = grounding_report(arg.backend_choice(a))
    for row in r.rows:
        if not row["grounded"]:
            print(printable(f"miss: scene {row['scene']} {row['text']!r}: meant {row['target']}, "
                            f"believed {row['believed']} ({row['status']}: {row['rationale']})"))
    objects = load_handwritten()[0] if r.settled_otherwise else {}
    for seed, moved in sorted(r.settled_otherwise.items()):
        print(f"warning: scene {seed} settled otherwise than recorded in {SETTLED.name} "
              f"({len(moved)} objects moved, up to {max(moved.values()) * 1000:.0f} mm): "
              "instructions naming positions in it may no longer hold; look at it "
              f"(freegrasp scenes generate --seed {seed} --objects {objects[seed]} --out out/) "
              "before trusting the figure, and see --record-settled")
    print(f"grounding {r.grounding:.3f} on {len(r.rows)} hand-written instructions "
          f"(labels: {r.labels}); {r.seconds:.0f} s")
    print(json.dumps(r.to_json()))


def _cmd_bench_localize(a: argparse.Namespace) -> None:
    from pipeline.backend_config import check_choice, load_backend_config
    from pipeline.evaluation.localization import localization_reports

    base = load_backend_config(a.config) if a.config else None
    if base is not None:  # the judged localizer takes the config's [localizer] options
        check_choice(replace(base, localizer=a.localizer), str(a.config))
    names = [a.localizer] + (["oracle"] if a.localizer != "oracle" else [])
    reports = localization_reports(names, a.scenes, a.seed, a.objects, base, a.dataset)
    for r in reports.values():
        print(r.markdown(), end="\n\n")
    source = {"dataset": str(a.dataset)} if a.dataset else {"seed": a.seed}
    out = {"localizer": a.localizer, **source, **reports[a.localizer].summary()}
    if a.localizer != "oracle":
        ps = reports["oracle"].summary()
        out["oracle_usable"] = ps["usable"]
        out["usable_vs_oracle"] = out["usable"] / ps["usable"] if ps["usable"] else None
        print(f"usable {out['usable']:.3f} against {ps['usable']:.3f} with oracle points "
              f"(ratio {out['usable_vs_oracle']:.3f})")
    print(json.dumps(out))


def _cmd_bench_fuzz(a: argparse.Namespace) -> None:
    from console.fuzz_recordings import fuzz_recordings
    from pipeline.fuzz import bench_fuzz

    reports = bench_fuzz(a.examples, a.seed, [t for t in a.targets if t != "recordings"])
    if "recordings" in a.targets:
        reports.append(fuzz_recordings(a.examples, a.seed))
    for r in reports:
        counts = ", ".join(f"{k} {v}" for k, v in r.outcomes.most_common())
        print(f"{r.target}: {r.examples} inputs, no traceback ({counts}); "
              f"{1000 * r.seconds / max(r.examples, 1):.1f} ms per input")
    print(json.dumps({"fuzz": [r.to_json() for r in reports], "tracebacks": 0}))


def _cmd_bench_clutter(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from pipeline.bench_clutter import bench_clutter

    bar = ProgressPrinter("clutter")
    r = bench_clutter(tuple(a.sizes), a.scenes, a.picks, a.seed, freeze=a.freeze,
                      progress=bar)
    bar.close()
    print(f"picks in clutter (objects at rest frozen: {FREEZE_WORDS[r['freeze']]}):")
    for n, v in r["sizes"].items():
        sp = v["split_s"]
        print(f"  {n:>2s} objects: {v['picks']} picks, success {v['success_rate']:.2f}, "
              f"no candidate on {v['no_candidate_rate']:.0%} of free objects tried, "
              f"wall/sim {v['wall_per_sim']:.2f} ({v['wall_s_per_pick']:.1f} s wall per "
              f"{v['sim_s_per_pick']:.1f} s simulated pick); physics {sp['physics']:.1f} s, "
              f"waking {sp['waking']:.1f} s, "
              f"planning {sp['planning']:.1f} s (checks {sp['checks']:.1f} s); episode of "
              f"{a.picks} picks {v['episode_wall_median_s']:.1f} s median")
    print(json.dumps(r))


def _cmd_bench_ik(a: argparse.Namespace) -> None:
    from robots.bench import main_bench_ik

    main_bench_ik(n=a.poses, seed=a.seed)


def _cmd_robot_urdf(a: argparse.Namespace) -> None:
    from robots.assets import write_combined_urdf

    print(f"wrote {write_combined_urdf(a.out)}")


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
    warn_skipped(recording.warnings)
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
    import os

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
    warn_skipped(r.warnings)
    print(f"wrote {where}: {len(r.rows)} rows from steps {r.step_ids}; "
          f"{len(r.skipped)} steps skipped")
    for sid, why in r.skipped:
        print(f"  #{sid}: {printable(why)}")


def warn_skipped(warnings: Sequence[str]) -> None:
    """One ``freegrasp: warning:`` line on stderr per damaged line or file left out."""
    for w in warnings:
        print(f"freegrasp: warning: {printable(w)}", file=sys.stderr, flush=True)


def _cmd_bench_console(a: argparse.Namespace) -> None:
    from console.bench import bench_console, format_bench

    r = bench_console(seed=a.seed, n_objects=a.objects, instruction=a.instruction,
                      repeats=a.repeats, new_tab=not a.no_browser)
    print(format_bench(r))
    print(json.dumps(r))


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
