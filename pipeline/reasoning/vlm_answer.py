"""What a reasoning VLM answers, and how it is read.

The answer asked for is a JSON object (:data:`DECISION_SCHEMA`, sent as a strict
``json_schema`` where the server supports it)::

    {"status": "ok" | "not_found" | "ambiguous", "mark_id": 3 | null,
     "class_name": "blue box", "is_target": false, "target_id": 5 | null,
     "rationale": "the mug 5 is under the box 3, which is free"}

:func:`parse_answer` reads that, and falls back to the paper's bracket answer
``[3, blue box]`` (with "pick object" / "remove obstacle" around it saying whether it is
the target) and to prose ("remove obstacle 5", "pick object 3", "ID 4"). It never raises:
text it cannot read gives ``form="none"`` and a ``problem`` saying why.
:func:`check_answer` validates against the drawn marks.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

from pipeline.vlm import ResponseSchema

AnswerStatus = Literal["ok", "not_found", "ambiguous"]
AnswerForm = Literal["json", "bracket", "prose", "none"]

DECISION_SCHEMA = ResponseSchema("grasp_decision", {
    "type": "object",
    "properties": {
        "status": {"type": "string", "enum": ["ok", "not_found", "ambiguous"],
                   "description": "ok when there is an object to grasp"},
        "mark_id": {"type": ["integer", "null"],
                    "description": "ID of the object to grasp now (null unless ok)"},
        "class_name": {"type": "string",
                       "description": "colour and name of that object, e.g. 'red mug'"},
        "is_target": {"type": "boolean",
                      "description": "true: pick object (the target); false: remove obstacle"},
        "target_id": {"type": ["integer", "null"],
                      "description": "ID of the described target, null if not seen"},
        "rationale": {"type": "string", "description": "one short sentence"},
    },
    "required": ["status", "mark_id", "class_name", "is_target", "target_id", "rationale"],
    "additionalProperties": False,
})

MAX_TEXT = 20_000  # characters of an answer that are read (a looping model can write more)
MAX_FIELD = 300

_FENCE = re.compile(r"```(?:json)?\s*(.*?)```", re.DOTALL | re.IGNORECASE)
_BRACKET = re.compile(r"\[\s*#?\s*(\d{1,6})\s*(?:,\s*([^\[\]\n]{0,120}?))?\s*\]")
_OBSTACLE = re.compile(r"\bremov\w*\s+(?:the\s+)?obstacles?\b", re.IGNORECASE)
_PICK = re.compile(r"\b(?:pick|grasp|grab)\w*\s+(?:up\s+)?(?:the\s+)?(?:target\s+)?"
                   r"(?:object|target|item)\b", re.IGNORECASE)
_ACTION_ID = re.compile(
    r"\b(?:(remov\w*)\s+(?:the\s+)?obstacles?|(?:pick|grasp|grab)\w*\s+(?:up\s+)?(?:the\s+)?"
    r"(?:target\s+)?(?:object|target|item))\s*(?:id\s*)?(?:number\s*)?[:#]?\s*(\d{1,6})\b",
    re.IGNORECASE)
_MENTION = re.compile(r"(?:\b(?:id|object|obstacle|mark|number|item)s?\s*(?:id\s*)?[:#]?\s*|#)"
                      r"(\d{1,6}(?:\s*(?:,|and|or|&)\s*#?\d{1,6})*)\b", re.IGNORECASE)
_NOT_FOUND = re.compile(r"\bnot[\s_-]*found\b|\bno (?:such|matching) object\b|\bcannot find\b|"
                        r"\bcan't find\b|\bis not (?:in|visible in) the (?:image|bin)\b",
                        re.IGNORECASE)
_DECISION_KEYS = {"status", "mark_id", "id", "object_id", "mark", "is_target"}
_AMBIGUOUS = re.compile(r"\bambiguous\b", re.IGNORECASE)


@dataclass(frozen=True)
class ParsedAnswer:
    """One answer, read. ``form`` how it was written ("none": unreadable, ``problem`` says
    why); ``status`` "ok" with ``mark_id`` the object to grasp, or "not_found" /
    "ambiguous" (``mark_id`` None); ``is_target`` None when the answer does not say;
    ``target_id`` the mark it takes for the target, if it says."""

    form: AnswerForm
    status: AnswerStatus | None = None
    mark_id: int | None = None
    class_name: str = ""
    is_target: bool | None = None
    target_id: int | None = None
    rationale: str = ""
    problem: str = ""

    @property
    def readable(self) -> bool:
        return self.form != "none"


def describe_ids(ids: Sequence[int]) -> str:
    """``"1..5"`` for a run, else ``"1, 2, 4"``; ``"none"`` when empty."""
    s = sorted(set(int(i) for i in ids))
    if not s:
        return "none"
    if len(s) > 2 and s == list(range(s[0], s[-1] + 1)):
        return f"{s[0]}..{s[-1]}"
    return ", ".join(str(i) for i in s)


def check_answer(answer: ParsedAnswer, ids: Sequence[int]) -> str:
    """Why ``answer`` cannot be acted on with the drawn marks ``ids`` ("" when it can)."""
    if not answer.readable:
        return answer.problem or "the answer could not be read"
    if answer.status == "ok":
        if answer.mark_id is None:
            return "the answer says ok but gives no mark_id"
        if answer.mark_id not in set(ids):
            return (f"{answer.mark_id} is not a drawn mark; the marks are {describe_ids(ids)}")
    return ""


# ----------------------------------------------------------------------------- parsing


def parse_answer(text: object) -> ParsedAnswer:
    """Read a reasoning answer (see the module docstring); never raises."""
    if not isinstance(text, str) or not text.strip():
        return ParsedAnswer("none", problem="the answer is empty")
    text = text[:MAX_TEXT]
    obj = _json_object(text)
    if obj is not None and _DECISION_KEYS & set(obj):
        return _from_json(obj)  # a JSON decision is taken as written, right or wrong
    got = _from_bracket(text)
    return got if got.readable else _from_prose(text)


def _json_object(text: str) -> dict[str, Any] | None:
    candidates = [m.group(1) for m in _FENCE.finditer(text)] + [text]
    decoder = json.JSONDecoder()
    for c in candidates:
        c = c.strip()
        starts = [i for i, ch in enumerate(c) if ch == "{"][:20]
        for i in starts:
            try:
                obj, _ = decoder.raw_decode(c, i)
            except (json.JSONDecodeError, RecursionError):
                continue
            if isinstance(obj, dict):
                return obj
    return None


def _as_int(x: Any) -> int | None:
    if isinstance(x, bool):
        return None
    if isinstance(x, int):
        return x
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e9:
        return int(x)
    if isinstance(x, str):
        m = re.fullmatch(r"\s*#?\s*(\d{1,6})\s*", x)
        return int(m.group(1)) if m else None
    return None


def _as_bool(x: Any) -> bool | None:
    if isinstance(x, bool):
        return x
    if isinstance(x, str) and x.strip().lower() in ("true", "false", "yes", "no"):
        return x.strip().lower() in ("true", "yes")
    return None


def _text(x: Any) -> str:
    return " ".join(str(x).split())[:MAX_FIELD] if x is not None else ""


def _status(x: Any) -> AnswerStatus | None:
    s = re.sub(r"[\s_-]+", "_", str(x).strip().lower()) if x is not None else ""
    if s in ("not_found", "notfound", "none", "missing", "absent"):
        return "not_found"
    if s in ("ambiguous", "unclear"):
        return "ambiguous"
    if s in ("ok", "found", "success", ""):
        return "ok"
    return None


def _from_json(d: dict[str, Any]) -> ParsedAnswer:
    key = next((k for k in ("mark_id", "id", "object_id", "mark") if k in d), None)
    raw_status = d.get("status")
    status = _status(raw_status)
    if status is None:
        return ParsedAnswer("none", problem=f"the JSON answer's status {_text(raw_status)!r} is "
                                            f"not one of ok, not_found, ambiguous")
    mark_id = _as_int(d[key]) if key else None
    if key and d[key] is not None and mark_id is None:
        return ParsedAnswer("none", problem=f"the JSON answer's {key} {_text(d[key])!r} is not "
                                            f"an integer mark ID")
    common = {"class_name": _text(d.get("class_name") or d.get("class") or ""),
              "target_id": _as_int(d.get("target_id")), "rationale": _text(d.get("rationale"))}
    if status != "ok":
        return ParsedAnswer("json", status, None, is_target=False, **common)
    if mark_id is None:
        return ParsedAnswer("none", problem="the JSON answer gives no mark_id (and its status "
                                            "is not not_found or ambiguous)")
    is_target = _as_bool(d.get("is_target"))
    if is_target is None:
        is_target = _action(json.dumps(d))
    return ParsedAnswer("json", "ok", mark_id, is_target=is_target, **common)


def _action(text: str) -> bool | None:
    """True for "pick object", False for "remove obstacle", None when neither (or both:
    then the last one said)."""
    last = max(((m.start(), False) for m in _OBSTACLE.finditer(text)), default=None)
    pick = max(((m.start(), True) for m in _PICK.finditer(text)), default=None)
    if last is None and pick is None:
        return None
    return max(x for x in (last, pick) if x is not None)[1]


def _from_bracket(text: str) -> ParsedAnswer:
    m = _BRACKET.search(text)
    if m is None:
        return ParsedAnswer("none", problem="no [ID, colour class] in the answer")
    cls = (m.group(2) or "").strip().strip("'\"` ").strip()
    rest = (text[:m.start()] + " " + text[m.end():]).strip()
    return ParsedAnswer("bracket", "ok", int(m.group(1)), _text(cls), _action(text),
                        rationale=_text(rest))


def _from_prose(text: str) -> ParsedAnswer:
    actions = list(_ACTION_ID.finditer(text))
    if actions:
        last = actions[-1]
        return ParsedAnswer("prose", "ok", int(last.group(2)), "", last.group(1) is None,
                            rationale=_text(text))
    mentioned = list(dict.fromkeys(int(n) for m in _MENTION.finditer(text)
                                   for n in re.findall(r"\d+", m.group(1))))
    if len(mentioned) == 1:
        return ParsedAnswer("prose", "ok", mentioned[0], "", _action(text), rationale=_text(text))
    if not mentioned and _NOT_FOUND.search(text):
        return ParsedAnswer("prose", "not_found", None, "", False, rationale=_text(text))
    if not mentioned and _AMBIGUOUS.search(text):
        return ParsedAnswer("prose", "ambiguous", None, "", False, rationale=_text(text))
    if mentioned:
        return ParsedAnswer("none", problem=f"the answer names several objects "
                                            f"({', '.join(map(str, mentioned[:6]))}) without "
                                            f"saying which to grasp")
    return ParsedAnswer("none", problem="the answer names no object ID")
