"""The operator surfaces: the ``freegrasp`` CLI and the viser web console.

Modules (imported on demand; this package imports nothing heavy):

* :mod:`console.cli` — the ``freegrasp`` command line (its entry point, and the small
  groups: run, robot, doctor, annotations); one module per larger group:
  :mod:`console.cli_scenes`, :mod:`console.cli_bench`, :mod:`console.cli_eval`,
  :mod:`console.cli_console`, :mod:`console.cli_train`; :mod:`console.cli_args` the
  argument checks and what the groups share;
* :mod:`console.controller` — the console's actions without a browser (one action at a
  time, worker thread, errors as notifications); :mod:`console.state` its data (the
  snapshot views read, annotations); :mod:`console.worlds` how worlds are made;
* :mod:`console.app` — the viser web app over the controller (``freegrasp console``);
* :mod:`console.panels` — the GUI folders (Instruction, Decision, Grasps, Execute, Scene,
  Dataset, Backends, Annotate);
* :mod:`console.scene_draw` / :mod:`console.robot_view` — the 3D scene and the animated
  UR5e + 2F-85;
* :mod:`console.session` / :mod:`console.annotations` — session records (JSONL + images)
  and their export as FreeGraspData rows (``freegrasp annotations export``);
* :mod:`console.tools.bench_console` — ``freegrasp bench console``;
* :mod:`console.run_episode` — ``freegrasp run``, one headless episode.
"""

import pipeline.threads  # noqa: F401 (OpenBLAS's spin, before numpy loads)
