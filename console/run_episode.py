"""``freegrasp run``: one headless episode in simulation, printed step by step and
written as an episode record."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from console.cli_args import backend_choice
from console.terminal import printable
from pipeline.episode import STOP_SETTINGS, EpisodeConfig, run_episode
from pipeline.records import StepRecord
from pipeline.step import Proposal
from pipeline.storage import EpisodeWriter
from pipeline.vlm.replay import use_call_store
from scenes.errors import FreeGraspError


def describe_step(rec: StepRecord) -> str:
    """The step as lines for a terminal; text from the instruction or a model is escaped
    (:func:`console.terminal.printable`), so it cannot move the cursor or recolour."""
    return "\n".join(printable(line) for line in _step_lines(rec))


def _step_lines(rec: StepRecord) -> list[str]:
    d = rec.decision
    lines = [f"step {rec.index}: {len(rec.marks)} marks: "
             + ", ".join(f"{m.id}{'=' + m.label if m.label else ''}" for m in rec.marks)]
    kind = "target" if d.is_target else "obstacle"
    lines.append(f"  decision: {d.status}: mark {d.mark_id} ({d.class_name}, {kind})")
    lines.append(f"  rationale: {d.rationale}")
    if rec.grasps and rec.chosen_grasp is not None:
        g = rec.grasps[rec.chosen_grasp]
        x, y, z = g.T_world_grasp[:3, 3]
        tilt = np.degrees(np.arccos(np.clip(-g.approach_world[2], -1, 1)))
        lines.append(f"  grasp {rec.chosen_grasp + 1}/{len(rec.grasps)}: at ({x:.3f}, {y:.3f}, "
                     f"{z:.3f}) m, width {g.width * 1000:.0f} mm, tilt {tilt:.0f} deg, "
                     f"score {g.score:.2f}")
    else:
        lines.append("  grasp: none")
    o = rec.outcome
    lines.append(f"  outcome: held {o.held}, placed {o.placed}, failure {rec.failure or '-'}"
                 f"{' (' + o.reason + ')' if o.reason and o.reason != 'ok' else ''}")
    t = rec.times
    lines.append(f"  times [s]: localize {t.localize:.3f} mark {t.mark:.3f} reason {t.reason:.3f} "
                 f"segment {t.segment:.3f} grasp {t.grasp:.3f} | decision {t.decision:.3f} "
                 f"| execute {t.execute:.1f}")
    return lines


def run_command(a: argparse.Namespace) -> int:
    from robots.world import SimWorld
    from scenes.freegraspdata import FreeGraspDataset

    choice = backend_choice(a)  # a bad config or call file fails before the simulation starts
    pipeline = choice.build()  # building loads no model
    use_call_store(pipeline, a.record_calls, a.replay)
    target = a.target
    if a.dataset is not None:
        if a.row is None:
            raise FreeGraspError("--dataset needs --row K (which scenario to run)")
        row = FreeGraspDataset(a.dataset)[a.row]
        folder = Path(a.dataset) / "scenes" / f"scene{row.scene_id}"
        instruction = a.instruction or row.annotation
        target = row.target_instance if target is None else target
        print(f"scenario {a.row}: scene {row.scene_id}, {row.category}, target {target}, "
              f"first picks {list(row.first_pick_instances)}")
        world = SimWorld.from_folder(folder)
    elif a.scene is not None:
        if not a.instruction:
            raise FreeGraspError("--scene needs --instruction \"...\"")
        instruction = a.instruction
        world = SimWorld.from_folder(a.scene)
    else:
        raise FreeGraspError("give --dataset DIR --row K, or --scene DIR/SCENE --instruction TEXT")
    ids = sorted(o.instance for o in world.scene.objects)
    if target is not None and target not in ids:
        world.close()
        raise FreeGraspError(f"--target {target} is not an object of the scene; its objects "
                             f"are {ids}")
    print(f"instruction: {instruction!r}")
    print(f"labels: {choice.labels}")
    writer = EpisodeWriter(a.out, {"instruction": instruction, "target": target,
                                   "backends": pipeline.backends}) if a.out else None

    def on_step(rec: StepRecord, p: Proposal) -> None:
        print(describe_step(rec), flush=True)
        if writer:
            writer.write_step(rec, p)

    with world:
        ep = run_episode(world, pipeline, instruction, target,
                         EpisodeConfig(a.max_steps, STOP_SETTINGS[a.stop]), on_step=on_step)
    print(printable(f"episode: {'success' if ep.success else 'failure'} after {len(ep.steps)} "
                    f"steps ({ep.stop_reason}); oracle picks {ep.oracle_steps}"))
    if writer:
        print(f"wrote {writer.finish(ep)}")
    return 0 if ep.success else 1
