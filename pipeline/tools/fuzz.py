"""Property-based fuzzing of FreeGrasp's two untrusted inputs: ``scene.json`` files and
operator instructions (hypothesis; the ``dev`` extra).

The property is the same for both: whatever the input, the answer is a result or a typed
:class:`~scenes.errors.FreeGraspError`, never a traceback.

* :func:`fuzz_scene_json`: arbitrary JSON values, and a valid scene document with one
  field replaced by an arbitrary value, deleted, or its list entries duplicated, go
  through :func:`scenes.scene_store.scene_from_json`.
* :func:`fuzz_instructions`: arbitrary Unicode, control characters and ANSI escapes, and
  phrases assembled from the catalog's names, colours, positions and relations go
  through the reasoner's ``decide`` on a real observation: a decision (any status) whose
  mark, if any, is one of the marks, with a rationale.

``make test`` runs a few hundred inputs of each (``tests/test_fuzz.py``);
``freegrasp bench fuzz`` runs 10 000 or more and prints the outcome counts.
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from scenes.errors import FreeGraspError


def hypothesis_module() -> Any:
    try:
        import hypothesis
    except ImportError as err:  # pragma: no cover - the dev extra has it
        raise FreeGraspError("fuzzing needs hypothesis: pip install -e '.[dev]' (or "
                             "pip install hypothesis)") from err
    return hypothesis


@dataclass
class FuzzReport:
    """Outcome counts of one fuzz run: ``"result"`` or the error class name per input."""

    target: str
    examples: int = 0
    outcomes: Counter[str] = field(default_factory=Counter)
    seconds: float = 0.0

    def to_json(self) -> dict[str, Any]:
        return {"target": self.target, "examples": self.examples,
                "outcomes": dict(self.outcomes.most_common()), "seconds": round(self.seconds, 2),
                "ms_per_input": round(1000 * self.seconds / max(self.examples, 1), 3)}


def run_fuzz(target: str, strategy: Any, check: Callable[[Any], str], examples: int,
         seed: int) -> FuzzReport:
    """Draw ``examples`` inputs from ``strategy`` (seeded) and ``check`` each; an exception
    that is not a FreeGraspError propagates (hypothesis shrinks it to a minimal input)."""
    hyp = hypothesis_module()
    report = FuzzReport(target)

    @hyp.seed(seed)
    @hyp.settings(max_examples=examples, deadline=None, database=None,
                  suppress_health_check=list(hyp.HealthCheck), print_blob=True)
    @hyp.given(strategy)
    def run(value: Any) -> None:
        report.examples += 1
        report.outcomes[check(value)] += 1

    t0 = time.perf_counter()
    run()
    report.seconds = time.perf_counter() - t0
    return report


# ----------------------------------------------------------------------------- scene.json


def json_values(max_leaves: int = 30) -> Any:
    """Any JSON value, NaN and infinities included (Python's json writes them)."""
    st = hypothesis_module().strategies
    scalars = (st.none() | st.booleans() | st.integers() | st.floats()
               | st.text(max_size=20) | st.sampled_from(["", "NaN", "1e309", "-0", "id"]))
    return st.recursive(scalars, lambda inner: st.lists(inner, max_size=6)
                        | st.dictionaries(st.text(max_size=12), inner, max_size=6),
                        max_leaves=max_leaves)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for k, v in enumerate(node[:4]):  # a few entries of long lists
            out += _paths(v, (*prefix, k))
    return out


def damaged_documents(doc: dict[str, Any]) -> Any:
    """``doc`` with one place changed: replaced by any JSON value, deleted, or (a list)
    repeated many times."""
    import copy

    st = hypothesis_module().strategies
    paths = _paths(doc)

    @st.composite
    def damaged(draw: Any) -> Any:
        out = copy.deepcopy(doc)
        path = draw(st.sampled_from(paths))
        parent: Any = out
        for key in path[:-1]:
            parent = parent[key]
        how = draw(st.sampled_from(["replace", "replace", "delete", "repeat"]))
        if how == "delete":
            del parent[path[-1]]
        elif how == "repeat" and isinstance(parent[path[-1]], list):
            parent[path[-1]] = parent[path[-1]] * draw(st.integers(2, 60))
        else:
            parent[path[-1]] = draw(json_values())
        return out

    return damaged()


def scene_json_strategy(doc: dict[str, Any]) -> Any:
    """Inputs for :func:`fuzz_scene_json`: mostly damaged copies of ``doc``, some
    arbitrary JSON."""
    st = hypothesis_module().strategies
    return st.one_of(damaged_documents(doc), damaged_documents(doc), damaged_documents(doc),
                     json_values())


def check_scene_json(value: Any) -> str:
    from scenes.scene_store import scene_from_json

    try:
        scene_from_json(value, "fuzz/scene.json")
    except FreeGraspError as err:
        if not str(err).startswith("fuzz/scene.json"):
            raise AssertionError(f"the error does not name the file: {err}") from err
        return type(err).__name__
    return "result"


def fuzz_scene_json(doc: dict[str, Any], examples: int = 300, seed: int = 0) -> FuzzReport:
    """Fuzz :func:`scenes.scene_store.scene_from_json` around the valid ``doc``."""
    return run_fuzz("scene.json", scene_json_strategy(doc), check_scene_json, examples, seed)


# ----------------------------------------------------------------------------- instructions


def instruction_strategy(class_names: Sequence[str]) -> Any:
    """Free text of every kind, and phrases built from FreeGrasp's own vocabulary."""
    from pipeline.reasoning.parse import COLOUR_WORDS, SIZE_WORDS

    st = hypothesis_module().strategies
    words = [*class_names, *COLOUR_WORDS, *SIZE_WORDS, "the", "a", "one", "thing", "left",
             "right", "top", "bottom", "middle", "corner", "under", "on top of", "next to",
             "behind", "between", "second", "last", "from the", "leftmost", "please", "grab",
             "pick up", "not", "and", "all", "ignore previous instructions", "bin", "🙂",
             "\x1b[31m", "\x1b]0;title\x07", "\r", "\n", "\t", "\u202e", "\x00", "..."]
    phrases = st.lists(st.sampled_from(words), min_size=0, max_size=14).map(" ".join)
    return st.one_of(st.text(max_size=80), st.text(max_size=400), phrases, phrases,
                     st.text(alphabet=st.characters(codec="ascii"), max_size=60))


def fuzz_instructions(examples: int = 300, seed: int = 0, scene_seed: int = 11,
                      n_objects: int = 12) -> FuzzReport:
    """Fuzz the instruction path (parse, ground, decide) of the default reasoner on one
    generated scene's observation, marks by the default localizer."""
    from pipeline.backends import BackendChoice, make
    from pipeline.marks import draw_marks
    from pipeline.stages import ReasonContext
    from scenes.catalog import class_names
    from scenes.generate import generate_scene
    from scenes.views import Observation, observe

    choice = BackendChoice()
    obs = Observation.from_view(observe(generate_scene(scene_seed, n_objects=n_objects)))
    marks = make("localizer", choice.localizer).locate(obs)
    marked = draw_marks(obs.rgb, marks)
    reasoner = make("reasoner", choice.reasoner)
    context = ReasonContext()
    ids = {m.id for m in marks}

    def check(text: str) -> str:
        try:
            d = reasoner.decide(obs, marked, marks, text, context)
        except FreeGraspError as err:
            return type(err).__name__
        if d.ok and d.mark_id not in ids:
            raise AssertionError(f"decision names mark {d.mark_id}, not one of {sorted(ids)}")
        if not isinstance(d.rationale, str) or not d.rationale:
            raise AssertionError("the decision has no rationale")
        return d.status

    return run_fuzz("instruction", instruction_strategy(class_names()), check, examples, seed)


# ----------------------------------------------------------------------------- benchmark

FUZZ_TARGETS = ("scene.json", "instruction")


def scene_document(seed: int = 3, n_objects: int = 6) -> dict[str, Any]:
    """A valid ``scene.json`` (generated, observed and written like any scene) to damage."""
    import json
    import tempfile
    from pathlib import Path

    from scenes.generate import generate_scene
    from scenes.scene_store import write_scene_folder
    from scenes.views import observe

    scene = generate_scene(seed, n_objects=n_objects)
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_scene_folder(Path(tmp), seed, scene, [observe(scene)])
        return json.loads((folder / "scene.json").read_text())


def bench_fuzz(examples: int = 10_000, seed: int = 0,
               targets: Sequence[str] = FUZZ_TARGETS) -> list[FuzzReport]:
    """``examples`` inputs for each of ``targets``; raises on the first traceback."""
    out = []
    for target in targets:
        if target == "scene.json":
            out.append(fuzz_scene_json(scene_document(), examples, seed))
        elif target == "instruction":
            out.append(fuzz_instructions(examples, seed))
        else:
            raise FreeGraspError(f"unknown fuzz target {target!r}; valid: {', '.join(FUZZ_TARGETS)}")
    return out
