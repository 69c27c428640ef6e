"""``freegrasp bench ...``: the benchmarks, each ending with one JSON line of its figures."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import replace
from pathlib import Path

from console import cli_args as arg
from console.terminal import printable
from scenes.limits import MAX_SCENE_OBJECTS as MAX_OBJECTS

FUZZ_TARGETS = ("scene.json", "instruction", "recordings")  # pipeline.tools.fuzz's, and ours


GRASP_PLACEMENTS = ("centre", "wall", "corner")  # pipeline.tools.bench_grasp.PLACEMENTS, unimported


FREEZE_WORDS = {"idle": "until something comes near or moves under them",
                "away": "while the arm is out of the bin", "off": "never"}


FREEZE_MODES = tuple(FREEZE_WORDS)  # robots.pick_config.FREEZE_MODES, without importing robots



def _bin_args(p: argparse.ArgumentParser, first_seed: int, dataset_help: str) -> None:
    """``--scenes``, ``--objects``, ``--seed`` (full generated bins from ``first_seed``) and
    ``--dataset`` (a build's stored views instead), as bench localize and occlusion take."""
    p.add_argument("--scenes", type=arg.positive_int, default=20, help="bins (default 20)")
    p.add_argument("--objects", type=arg.int_in(1, MAX_OBJECTS, "objects"), default=20,
                   help="objects per bin (default 20: full bins)")
    p.add_argument("--seed", type=arg.seed, default=first_seed,
                   help=f"seed of the first bin (default {first_seed})")
    p.add_argument("--dataset", type=Path, default=None, metavar="DIR", help=dataset_help)

def add_bench(sub: argparse._SubParsersAction) -> None:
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
                    "looked at again (default: the episode engine's, 2; 0: never)")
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
    cl.add_argument("--pushes", type=arg.non_negative_int, default=0,
                    help="pushes per episode when no free object can be picked (default 0: "
                    "the episode ends there)")
    cl.set_defaults(func=_cmd_bench_clutter)
    rp = s.add_parser("replay", help="an episode run's recorded picks executed again in fresh "
                      "worlds: which failures an executor or physics change turns into picks",
                      description="Execute the grasps an 'eval episodes' run recorded, step by "
                      "step, in a fresh world of each episode's scene (the simulation is "
                      "deterministic, so an unchanged arm reproduces the run). Lines marked + "
                      "are picks the current code places and the run did not, - the reverse; "
                      "after a changed step the bin differs (diverged). Then one JSON line.")
    rp.add_argument("run", type=Path, help="the run folder of 'eval episodes --out'")
    rp.add_argument("--dataset", type=Path, default=None,
                    help="the dataset folder (default: the one the run's run.json names)")
    rp.add_argument("--rows", nargs="+", default=None,
                    help="episode rows to replay (default all), e.g. 15 24")
    rp.set_defaults(func=_cmd_bench_replay)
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
    _bin_args(lo, 9000, "judge the stored views of this build of ours (freegrasp scenes "
              "build), --scenes of them spread over its scenes, instead of generated bins "
              "(--seed and --objects are then unused): its ambiguous scenarios put objects "
              "of one class side by side")
    lo.add_argument("--config", type=Path, default=None, metavar="TOML",
                    help="backend settings from a TOML file (see README, 'Model backends'): "
                    "its [localizer] table (e.g. [localizer.merge]) goes to the judged "
                    "localizer, its other stages' backends and settings to both")
    lo.set_defaults(func=_cmd_bench_localize)
    oc = s.add_parser("occlusion", help="the estimated occlusion graph against the true one: "
                      "edge precision and recall by hidden fraction",
                      description="Perceive generated bins (seeds SEED, SEED+1, ...) or a "
                      "build's stored views with the default backends (or --localizer), "
                      "estimate what lies on what over the marks, and judge each edge against "
                      "the simulator's hidden fractions: precision (an edge is right when its "
                      "occluder hides some of the other), recall over the edges hiding 5 % "
                      "or more, by band of hidden fraction, the class pairs most often wrong; "
                      "each estimator also on the objects' true masks instead of the "
                      "perceived regions. Then one JSON line.")
    oc.add_argument("--localizer", choices=("oracle", "depth"), default="oracle",
                    help="marks from this localizer (default oracle, the paper's GT "
                    "localization; depth: no truth at all)")
    _bin_args(oc, 9100, "judge --scenes stored views of this build of ours instead of "
              "generated bins")
    oc.add_argument("--estimators", nargs="+", choices=("rules", "learned"),
                    default=["rules", "learned"], help="which estimates to judge, side by "
                    "side in one run (default both)")
    oc.add_argument("--picture", type=Path, default=None, metavar="PNG",
                    help="also write a bar chart of the class pairs most often wrong, each "
                    "estimator's missed and false edges side by side")
    oc.add_argument("--occlusion-weights", type=Path, default=None, metavar="FILE",
                    help="the learned estimator's weights (default the shipped "
                    "pipeline/occlusion/weights/occlusion.safetensors)")
    oc.set_defaults(func=_cmd_bench_occlusion)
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
    c.add_argument("--speed", type=arg.non_negative_float, default=1.0,
                   help="execution playback as in 'freegrasp console' (default 1, real time: "
                   "the operator's figures; faster only to check the bench runs)")
    c.set_defaults(func=_cmd_bench_console)


def _cmd_bench_scenes(a: argparse.Namespace) -> None:
    from scenes.tools.bench_scenes import bench_scenes

    r = bench_scenes(a.scenes, a.objects, a.dataset_scenarios, a.workers)
    print(f"scene with {r['objects']} objects at {r['resolution']} (median of {r['scenes']}):")
    for k in ("settle_s", "render_s", "ground_truth_s", "scene_s", "scene_max_s"):
        print(f"  {k:16s} {r[k]:.3f}")
    if "dataset_build_s" in r:
        print(f"dataset of {r['dataset_scenarios']} scenarios ({r['dataset_scenes']} scenes, "
              f"{r['dataset_workers']} workers): {r['dataset_build_s']:.1f} s")
    print(json.dumps(r))


def _cmd_bench_step(a: argparse.Namespace) -> None:
    from pipeline.tools.bench_step import STAGES, bench_all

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
    from pipeline.tools.bench_grasp import bench_grasp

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
    from robots.tools.bench_pick import main_bench_pick

    main_bench_pick(seeds=a.seeds, classes=a.classes)


def _cmd_bench_grounding(a: argparse.Namespace) -> None:
    from pipeline.tools.handwritten import (
        SETTLED,
        grounding_report,
        load_handwritten,
        record_settled,
    )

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


def _cmd_bench_occlusion(a: argparse.Namespace) -> None:
    from console.progress import ProgressPrinter
    from pipeline.backends import BackendChoice
    from pipeline.evaluation.occlusion import FRACTION_BANDS, MIN_FRACTION, occlusion_reports

    bar = ProgressPrinter("occlusion")
    reports = occlusion_reports(a.scenes, a.seed, a.objects, BackendChoice(localizer=a.localizer),
                                a.dataset, progress=bar, estimators=a.estimators,
                                weights=a.occlusion_weights)
    bar.close()
    rows = [r.summary() for r in reports.values()]
    bands = [name for _, _, name in FRACTION_BANDS]
    print(f"occlusion edges, marks from {a.localizer} ({rows[0]['views']} views); recall over "
          f"edges hiding >= {MIN_FRACTION:.0%}")
    print("| estimator | precision | recall | F1 | " + " | ".join(f"found {b}" for b in bands)
          + " | s per view |")
    print("| --- " * (5 + len(bands)) + "|")
    for r in rows:
        found = " | ".join(f"{r['by_fraction'][b]['found']}/{r['by_fraction'][b]['true']}"
                           for b in bands)
        print(f"| {r['estimator']} | {r['precision']:.3f} | {r['recall']:.3f} | {r['f1']:.3f} "
              f"| {found} | {r['seconds_per_view']:.3f} |")
    for r in rows:
        worst = ", ".join(f"{pair} ({n})" for pair, n in r["worst_pairs"])
        print(f"most often wrong ({r['estimator']}): {worst or 'none'}")
    if a.picture is not None:
        from pipeline.evaluation.occlusion import worst_pairs_png
        from scenes.files import atomic_write_bytes

        perceived = [r for name, r in reports.items() if not name.endswith("true masks")]
        atomic_write_bytes(a.picture, worst_pairs_png(perceived))
        print(f"wrote {a.picture}")
    source = {"dataset": str(a.dataset)} if a.dataset else {"seed": a.seed}
    print(json.dumps({"localizer": a.localizer, **source, "estimators": rows}))


def _cmd_bench_fuzz(a: argparse.Namespace) -> None:
    from console.tools.fuzz_recordings import fuzz_recordings
    from pipeline.tools.fuzz import bench_fuzz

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
    from pipeline.tools.bench_clutter import bench_clutter

    bar = ProgressPrinter("clutter")
    r = bench_clutter(tuple(a.sizes), a.scenes, a.picks, a.seed, freeze=a.freeze,
                      pushes=a.pushes, progress=bar)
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
        if a.pushes:
            print(f"     {v['pushes']} pushes, {v['push_wall_s']:.1f} s wall for "
                  f"{v['push_sim_s']:.1f} s simulated")
    print(json.dumps(r))


def _cmd_bench_replay(a: argparse.Namespace) -> None:
    from pipeline.tools.replay_picks import replay_run, summary

    picks = replay_run(a.run, a.dataset, a.rows, progress=lambda line: print(printable(line)))
    r = summary(picks)
    b = r["before_divergence"]
    print(f"{r['picks']} picks: placed {r['placed']['recorded']} recorded, {r['placed']['now']} "
          f"now; lost in the lift or transfer {r['lost']['recorded']} recorded, "
          f"{r['lost']['now']} now; before any divergence {b['won']} won and {b['lost']} lost "
          f"of {b['picks']}")
    print(json.dumps(r))


def _cmd_bench_ik(a: argparse.Namespace) -> None:
    from robots.tools.bench_ik import main_bench_ik

    main_bench_ik(n=a.poses, seed=a.seed)


def _cmd_bench_console(a: argparse.Namespace) -> None:
    from console.tools.bench_console import bench_console, format_bench

    r = bench_console(seed=a.seed, n_objects=a.objects, instruction=a.instruction,
                      repeats=a.repeats, speed=a.speed, new_tab=not a.no_browser)
    print(format_bench(r))
    print(json.dumps(r))
