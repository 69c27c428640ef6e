"""``freegrasp eval ...``: the evaluation commands (static tables, baselines side by side,
simulated episodes, instruction statistics, the report)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from console import cli_args as arg

CATEGORY_ORDER = tuple(f"{d} {w} ambiguity" for d in ("Easy", "Medium", "Hard")
                       for w in ("without", "with"))
"""The paper's column order."""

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
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run on a Ray cluster instead (auto, ray://HEAD:10001, or local; needs "
                   "the ray extra, FreeGrasp on every node and --dataset / --out on a shared "
                   "file system); same results as a local run")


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

    from pipeline.evaluation.variants import VARIANTS

    bl = s.add_parser("baselines", help="baselines and ablations side by side on the same rows",
                      description="One static run per variant in --out/VARIANT/ (each resumable), "
                      "then one table of all of them beside the paper's rows: " + "; ".join(
                          f"{k}: {v[0]}" for k, v in VARIANTS.items()) + ". Each variant "
                      "changes one stage of the base backends (the flags, default truth-free).")
    _add_run_flags(bl)
    bl.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=None,
                    help="which variants (default: all)")
    arg.add_backend_flags(bl)
    bl.set_defaults(func=_cmd_baselines)

    ep = s.add_parser("episodes", help="full simulated episodes: SR, PE, SPL per category under "
                      "the three stop settings", description="Run every row (or --limit rows) "
                      "as a simulated episode with the arm, until the target is in the blue bin "
                      "or the episode ends; report SR, PE and SPL per category under the stop "
                      "settings (S,P,M), (P,M) and (P) (one run under (P) gives all three), the "
                      "failures by kind and stage, and write each episode's record and, for a "
                      "failed one, a contact sheet PNG in --out/episodes/rowK/.")
    _add_run_flags(ep)
    ep.add_argument("--max-steps", type=arg.positive_int, default=8,
                    help="step limit per episode (default 8)")
    ep.add_argument("--name", default="", help="this run's name in tables")
    arg.add_backend_flags(ep, grasper=True)
    ep.set_defaults(func=_cmd_episodes)

    stp = s.add_parser("stats", help="instruction statistics per category: embedding "
                       "similarity, Rouge-L, grounding", description="Per category the mean "
                       "pairwise embedding similarity (the shipped all-MiniLM-L6-v2) and Rouge-L "
                       "of each scenario's instructions and, from a static run (--static), the "
                       "fraction of instructions grounded to the target; histograms as PNG. "
                       "Works on a build and on rows exported from console sessions "
                       "(`freegrasp annotations export`).")
    stp.add_argument("--dataset", type=Path, required=True,
                     help="dataset folder (a build, or a folder holding an exported parquet)")
    stp.add_argument("--out", type=Path, required=True, help="output folder")
    stp.add_argument("--static", type=Path, default=None,
                     help="a static run folder of the same dataset, for the grounding column")
    stp.add_argument("--title", default="Instruction statistics", help="heading of stats.md")
    stp.set_defaults(func=_cmd_stats)

    rp = s.add_parser("report", help="one Markdown report of the runs in a folder",
                      description="Collect the static, baseline, episode and instruction "
                      "results under FOLDER (results.json, episodes.json, stats.json, one or "
                      "two levels down) into FOLDER/report.md: tables, charts, the commands, "
                      "the machine, the backends, the dataset seed and the git commit.")
    rp.add_argument("folder", type=Path, help="folder holding the runs")
    rp.add_argument("--out", type=Path, default=None, help="report file (default "
                    "FOLDER/report.md)")
    rp.add_argument("--readme", type=Path, default=None, metavar="FILE",
                    help="also regenerate the section of FILE between the lines "
                    "<!-- eval-report:begin --> and <!-- eval-report:end --> with the "
                    "results tables (docs/evaluation.md's)")
    rp.add_argument("--brief", type=Path, default=None, metavar="FILE",
                    help="also regenerate the section of FILE between the lines "
                    "<!-- eval-brief:begin --> and <!-- eval-brief:end --> with the short "
                    "form: RSR per category, one line per backend set, and the episodes' "
                    "SR (the README's)")
    rp.set_defaults(func=_cmd_report)

    al = s.add_parser("all", help="everything above on one dataset, then the report",
                      description="eval static on every row (or --limit), eval baselines on "
                      "--baseline-rows rows, eval episodes on --episodes rows, eval stats, then "
                      "eval report, into --out/{static,baselines,episodes,stats}/ and "
                      "--out/report.md. Resumable like each part.")
    _add_run_flags(al)
    al.add_argument("--baseline-rows", type=arg.non_negative_int, default=None,
                    help="rows per baseline variant (default: as --limit; 0: no baselines)")
    al.add_argument("--variants", nargs="+", choices=tuple(VARIANTS), default=None,
                    help="baseline variants (default: all)")
    al.add_argument("--episodes", type=arg.non_negative_int, default=60,
                    help="rows run as simulated episodes (default 60, 10 per category as in "
                    "the paper's robot table; 0: none)")
    al.add_argument("--max-steps", type=arg.positive_int, default=8,
                    help="step limit per episode (default 8)")
    arg.add_backend_flags(al, grasper=True)
    al.set_defaults(func=_cmd_all)


def _progress(label: str):
    from console.progress import ProgressPrinter

    return ProgressPrinter(label)


def _cmd_static(a: argparse.Namespace) -> None:
    import time

    from pipeline.evaluation import evaluate_static, write_static

    arg.output_folder(a.out)
    t0 = time.perf_counter()
    bar = _progress("evaluating scenes")
    r = evaluate_static(a.dataset, a.out, arg.backend_choice(a), a.limit, a.workers, bar,
                        a.record_calls, a.replay, a.name, a.ray)
    bar.close()
    written = write_static(a.out, [r], run_meta(a.argv))
    print(r.format())
    print(f"wrote {', '.join(str(Path(a.out) / f) for f in written)}")
    print(json.dumps({"backends": r.backends, "labels": r.labels, "rows": len(r.rows),
                      "table": r.to_json()["table"], "localization": r.localization,
                      "stage_seconds": r.stage_seconds(), "workers": a.workers,
                      "cpus": os.cpu_count(), "wall_s": round(time.perf_counter() - t0, 1)}))


def _cmd_baselines(a: argparse.Namespace) -> None:
    from pipeline.evaluation import write_static
    from pipeline.evaluation.suite import evaluate_suite

    arg.output_folder(a.out)
    bar = _progress("baselines")
    runs = evaluate_suite(a.dataset, a.out, arg.backend_choice(a), a.variants, a.limit,
                          a.workers, bar, a.ray)
    bar.close()
    written = write_static(a.out, runs, run_meta(a.argv))
    for r in runs:
        t = r.table()
        print(f"{r.name:44s} " + " ".join(
            f"{t[c]['rsr'][0]:.2f}" if c in t else "  - " for c in CATEGORY_ORDER))
    print(f"wrote {', '.join(str(Path(a.out) / f) for f in written)}")
    print(json.dumps({"runs": {r.name: {"rows": len(r.rows), "rsr": {
        c: v["rsr"][0] for c, v in r.table().items()}} for r in runs}}))


def _cmd_episodes(a: argparse.Namespace) -> None:
    import time

    from pipeline.evaluation.episodes import evaluate_episodes, write_episodes

    arg.output_folder(a.out)
    t0 = time.perf_counter()
    bar = _progress("episodes")
    r = evaluate_episodes(a.dataset, a.out, arg.backend_choice(a), a.limit, a.workers,
                          a.max_steps, bar, a.name, a.ray)
    bar.close()
    written = write_episodes(a.out, r, run_meta(a.argv))
    print(r.markdown())
    print(f"wrote {', '.join(str(Path(a.out) / f) for f in written)} and "
          f"{Path(a.out) / 'episodes'}/row*/ (episode records; contact_sheet.png per failure)")
    doc = r.to_json()
    print(json.dumps({"episodes": doc["episodes"], "all": {s: t.get("all") for s, t in
                                                           doc["table"].items()},
                      "failures": doc["failures"], "median_episode_s": doc["median_episode_s"],
                      "workers": a.workers, "wall_s": round(time.perf_counter() - t0, 1)}))


def run_meta(argv: list[str]) -> dict[str, object]:
    """The command, machine, software and git commit, for the files a command writes."""
    import datetime
    import platform
    import shlex
    import subprocess

    import torch

    from scenes.environment import machine_description, package_versions

    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True, timeout=10, cwd=Path(__file__).resolve().parent
                                ).stdout.strip() or None
        dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                                    capture_output=True, text=True, timeout=10,
                                    cwd=Path(__file__).resolve().parent).stdout.strip())
    except (OSError, subprocess.SubprocessError):
        commit, dirty = None, False
    return {"command": "freegrasp " + " ".join(shlex.quote(x) for x in argv),
            "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "machine": machine_description(),
            "python": platform.python_version(), "torch": torch.__version__,
            "packages": package_versions(),
            "commit": (commit + ("+changes" if dirty else "")) if commit else None}


def _cmd_stats(a: argparse.Namespace) -> None:
    from pipeline.evaluation.stats import (
        dataset_rows,
        instruction_stats,
        static_rows_of,
        write_stats,
    )

    arg.output_folder(a.out)
    rows = dataset_rows(a.dataset)
    static = static_rows_of(a.static) if a.static else []
    st = instruction_stats(rows, static)
    written = write_stats(a.out, st, a.title, run_meta(a.argv))
    print(st.markdown(a.title))
    print(f"wrote {', '.join(str(Path(a.out) / f) for f in written)}")
    print(json.dumps(st.summary()))


def _cmd_report(a: argparse.Namespace) -> None:
    from pipeline.evaluation.report import update_readme, write_report

    path = write_report(a.folder, a.out)
    print(f"wrote {path}")
    if a.readme is not None:
        print(f"updated {update_readme(a.readme, a.folder)}")
    if a.brief is not None:
        print(f"updated {update_readme(a.brief, a.folder, brief=True)}")


def _cmd_all(a: argparse.Namespace) -> None:
    """static, baselines, episodes, stats, then the report, each into its own folder."""
    from pipeline.evaluation import evaluate_static, write_static
    from pipeline.evaluation.episodes import evaluate_episodes, write_episodes
    from pipeline.evaluation.report import write_report
    from pipeline.evaluation.stats import dataset_rows, instruction_stats, write_stats
    from pipeline.evaluation.suite import evaluate_suite

    out = arg.output_folder(a.out)
    choice = arg.backend_choice(a)
    meta = run_meta(a.argv)
    bar = _progress("static")
    static = evaluate_static(a.dataset, out / "static", choice, a.limit, a.workers, bar,
                             name="ours: " + str(choice), ray=a.ray)
    bar.close()
    write_static(out / "static", [static], meta)
    print(static.format())
    if a.baseline_rows != 0:
        bar = _progress("baselines")
        rows = a.baseline_rows if a.baseline_rows is not None else a.limit
        # the base variant is the static run above when it covers the same rows
        runs = evaluate_suite(a.dataset, out / "baselines", choice, a.variants, rows,
                              a.workers, bar, a.ray, ours=static if rows == a.limit else None)
        bar.close()
        write_static(out / "baselines", runs, meta)
    if a.episodes:
        bar = _progress("episodes")
        eps = evaluate_episodes(a.dataset, out / "episodes", choice, a.episodes, a.workers,
                                a.max_steps, bar, "ours", a.ray)
        bar.close()
        write_episodes(out / "episodes", eps, meta)
        print(eps.markdown())
    st = instruction_stats(dataset_rows(a.dataset), static.rows)
    write_stats(out / "stats", st, "Instruction statistics", meta)
    print(f"wrote {write_report(out)}")
