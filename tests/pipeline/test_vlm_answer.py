"""Reading a reasoning VLM's answer: JSON, the paper's ``[id, colour class]``, prose;
property-based (hypothesis): any input gives a typed result, never an exception, and a
valid answer embedded in noise is read exactly."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.reasoning.vlm_answer import (
    DECISION_SCHEMA,
    check_answer,
    describe_ids,
    parse_answer,
)


def test_the_schema_is_strict() -> None:
    s = DECISION_SCHEMA.schema
    assert s["additionalProperties"] is False and set(s["required"]) == set(s["properties"])
    fmt = DECISION_SCHEMA.response_format()
    assert fmt["json_schema"]["strict"] is True and fmt["json_schema"]["name"] == "grasp_decision"


@pytest.mark.parametrize(("text", "form", "mark_id", "is_target", "class_name"), [
    ('{"status": "ok", "mark_id": 3, "class_name": "red mug", "is_target": true, '
     '"target_id": 3, "rationale": "free"}', "json", 3, True, "red mug"),
    ('```json\n{"mark_id": "4", "is_target": "false"}\n```', "json", 4, False, ""),
    ("Answer: [5, 'yellow banana']", "bracket", 5, None, "yellow banana"),
    ("remove obstacle [2, blue box]", "bracket", 2, False, "blue box"),
    ("pick object [6, green can] since it is free", "bracket", 6, True, "green can"),
    ("Remove obstacle 5 first.", "prose", 5, False, ""),
    ("The target is object 5, but object 3 lies on it, so remove obstacle 3.", "prose", 3,
     False, ""),
    ("ID 4", "prose", 4, None, ""),
    ("#7", "prose", 7, None, ""),
])
def test_answer_forms(text, form, mark_id, is_target, class_name) -> None:
    a = parse_answer(text)
    assert (a.form, a.status, a.mark_id, a.is_target, a.class_name) == \
        (form, "ok", mark_id, is_target, class_name)


@pytest.mark.parametrize(("text", "status"), [
    ('{"status": "not_found", "mark_id": null, "class_name": "pear"}', "not_found"),
    ('{"status": "ambiguous", "mark_id": null}', "ambiguous"),
    ("The banana is not found in the bin.", "not_found"),
    ("That is ambiguous: there are two mugs.", "ambiguous"),
])
def test_nothing_to_grasp(text, status) -> None:
    a = parse_answer(text)
    assert a.status == status and a.mark_id is None and a.readable


@pytest.mark.parametrize(("text", "problem"), [
    ("", "empty"), ("I cannot help with that.", "names no object ID"),
    ("Objects 1 and 2 both look like mugs.", "names several objects (1, 2)"),
    ('{"status": "ok", "mark_id": null}', "gives no mark_id"),
    ('{"status": "maybe", "mark_id": 2}', "status 'maybe'"),
    ('{"mark_id": "two"}', "is not an integer"),
])
def test_unreadable_answers_say_why(text, problem) -> None:
    a = parse_answer(text)
    assert not a.readable and problem in a.problem


def test_a_json_decision_is_not_second_guessed_by_its_rationale() -> None:
    a = parse_answer('{"status": "ok", "mark_id": null, "rationale": "remove obstacle 5"}')
    assert not a.readable


def test_check_against_the_drawn_marks() -> None:
    assert check_answer(parse_answer("pick object 3"), [1, 2, 3]) == ""
    assert check_answer(parse_answer("pick object 7"), [1, 2, 3, 4, 5]) == \
        "7 is not a drawn mark; the marks are 1..5"
    assert check_answer(parse_answer("pick object 7"), [2, 4]) == \
        "7 is not a drawn mark; the marks are 2, 4"
    assert check_answer(parse_answer("not found"), [1]) == ""
    assert describe_ids([]) == "none" and describe_ids([3, 1, 2]) == "1..3"


# ----------------------------------------------------------------------------- properties

plain = st.text(st.characters(blacklist_characters="{}[]#", blacklist_categories=("Cs", "Nd")),
                max_size=40)
words = st.text(st.characters(whitelist_categories=("Ll",), whitelist_characters=" "),
                min_size=1, max_size=20).filter(lambda s: s.strip() != "")


@settings(max_examples=300, deadline=None)
@given(st.one_of(st.text(max_size=300), st.integers(), st.none(), st.binary(max_size=20),
                 st.lists(st.sampled_from(['{', '}', '"mark_id"', ':', '7', 'null', '[', ']',
                                           ',', 'object', 'remove obstacle', 'pick object',
                                           '"status"', '"ok"', 'true', '```json', ' ']),
                          max_size=30).map("".join)))
def test_any_input_gives_a_typed_answer(text) -> None:
    a = parse_answer(text)
    assert a.form in ("json", "bracket", "prose", "none")
    if a.readable:
        assert a.status in ("ok", "not_found", "ambiguous")
        assert (a.mark_id is not None) == (a.status == "ok")
    else:
        assert a.problem
    assert isinstance(check_answer(a, [1, 2, 3]), str)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 9999), words, st.booleans(), st.one_of(st.none(), st.integers(1, 99)),
       plain, plain, st.booleans())
def test_a_json_answer_in_noise_is_read_exactly(mark_id, cls, is_target, target_id, before,
                                                after, fenced) -> None:
    body = json.dumps({"status": "ok", "mark_id": mark_id, "class_name": cls,
                       "is_target": is_target, "target_id": target_id, "rationale": "because"})
    text = f"{before}```json\n{body}\n```{after}" if fenced else f"{before}{body}{after}"
    a = parse_answer(text)
    assert (a.form, a.status, a.mark_id, a.is_target, a.target_id) == \
        ("json", "ok", mark_id, is_target, target_id)
    assert a.class_name == " ".join(cls.split())


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 9999), words, st.sampled_from(["pick object", "remove obstacle", ""]),
       plain, plain)
def test_a_bracket_answer_in_prose_is_read_exactly(mark_id, cls, action, before, after) -> None:
    a = parse_answer(f"{before} {action} [{mark_id}, {cls}] {after}")
    assert (a.form, a.mark_id, a.class_name) == ("bracket", mark_id, " ".join(cls.split()))
    assert a.is_target == {"pick object": True, "remove obstacle": False, "": None}[action]
