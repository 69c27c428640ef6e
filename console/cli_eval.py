"""``freegrasp eval ...``: the evaluation commands (static tables, baselines side by side,
simulated episodes, instruction statistics, the report)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from console import cli_args as arg

STATIC_HELP = ("Localize, mark, recognise, reason and segment every row of a dataset built by "
               "`freegrasp scenes build`; write results.json, results.md and rsr.png / ssr.png "
               "(ours beside the paper's rows) in --out and print the backends, where the "
               "marks' labels came from, RSR and SSR per category (mean +- std over the three "
               "instruction splits), localization AP / AR / F1 and seconds per stage. The "
               "default is truth-free: oracle points without labels, the learned recognizer, "
               "the geometric reasoner, watershed masks. A run interrupted or repeated in the "
               "same --out resumes; --workers N gives the same results for any N.")


def _add_run_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument("--dataset", type=Path, required=True, help="dataset folder")
    p.add_argument("--out", type=Path, required=True,
                   help="run folder (created; a run already there with the same settings "
                   "resumes)")
    p.add_argument("--limit", type=arg.positive_int, default=None,
                   help="evaluate at most this many rows, spread over the categories")
    p.add_argument("--workers", type=arg.workers, default=1,
                   help="worker processes (default 1; results are the same for any number)")


def add_eval(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("eval", help="the paper's tables: static RSR / SSR, baselines, episodes, "
                       "instruction statistics, the report",
                       description="Evaluation commands; each writes its files in --out.")
    s = p.add_subparsers(dest="eval_cmd", required=True)
    st = s.add_parser("static", help="RSR / SSR per category and localization on a dataset "
                      "(no arm)", description=STATIC_HELP)
    _add_run_flags(st)
    st.add_argument("--name", default="", help="this run's name in tables (default: backends)")
    arg.add_backend_flags(st)
    arg.add_call_flags(st)
    st.set_defaults(func=_cmd_static)


def _progress(label: str):
    from console.progress import ProgressPrinter

    return ProgressPrinter(label)


def _cmd_static(a: argparse.Namespace) -> None:
    from pipeline.evaluation import evaluate_static, write_static

    arg.output_folder(a.out)
    bar = _progress("evaluating scenes")
    r = evaluate_static(a.dataset, a.out, arg.backend_choice(a), a.limit, a.workers, bar,
                        a.record_calls, a.replay, a.name)
    bar.close()
    written = write_static(a.out, [r])
    print(r.format())
    print(f"wrote {', '.join(str(Path(a.out) / f) for f in written)}")
    print(json.dumps({"backends": r.backends, "labels": r.labels, "rows": len(r.rows),
                      "table": r.to_json()["table"], "localization": r.localization,
                      "stage_seconds": r.stage_seconds(), "workers": a.workers,
                      "cpus": os.cpu_count()}))
