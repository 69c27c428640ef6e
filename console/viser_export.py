"""A recording (a console session or an evaluation episode) as a ``.viser`` file for
viser's offline player: ``freegrasp console --session DIR --export-viser FILE``.

The file plays the recorded steps in order, ``seconds_per_step`` each: the workcell, then
per step its point cloud, marks, grasp candidates, chosen mask and estimated occlusion
graph as they were recorded (:func:`console.history.draw_recorded_step`), with the step's
title as a label over the bin. It is made with viser's own serializer
(``ViserServer.get_scene_serializer``) on a loopback server that no browser connects to,
in the format viser's static client plays (viser's documentation on embedding
``.viser`` recordings). The workcell drawn is the default one (a recording does not
store its own). Steps recorded without depth show their title only.
"""

from __future__ import annotations

from pathlib import Path

from console.history import draw_recorded_step
from console.recording import Recording, beliefs
from console.scene_draw import SceneDrawer, graph_arrows
from scenes.errors import FreeGraspError
from scenes.metagraspnet import atomic_write_bytes
from scenes.workcell import Workcell

SECONDS_PER_STEP = 3.0
TITLE_AT = (0.5, 0.0, 0.35)
"""Where the step's title floats [m, world]: above the red bin."""


def export_viser(recording: Recording, out: Path | str, seconds_per_step: float = SECONDS_PER_STEP,
                 stride: int = 3) -> int:
    """Write ``recording`` to ``out`` (a ``.viser`` file); returns its size [bytes]."""
    import viser

    from console.app import free_port

    if not recording.steps:
        raise FreeGraspError(f"{recording.folder}: the recording has no step to export")
    if seconds_per_step <= 0:
        raise FreeGraspError(f"seconds per step must be > 0, got {seconds_per_step}")
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        serializer = server.get_scene_serializer()
        draw = SceneDrawer(server, stride=stride)
        draw.draw_workcell(Workcell.default())
        for step in recording.steps:
            obs = draw_recorded_step(draw, step)
            b = beliefs(step.record)
            draw.draw_graph(obs, step.marks(), graph_arrows(
                set(b.edges) if b else set(), b.chain_edges if b else set(), None))
            server.scene.add_label("/title", step.title(), position=TITLE_AT)
            serializer.insert_sleep(seconds_per_step)
        data = serializer.serialize()
    finally:
        server.stop()
    atomic_write_bytes(Path(out), data)
    return len(data)
