"""The ``openai`` reasoner against a real local server speaking the OpenAI protocol: the
request (marked image, prompt, sampling, schema), the answer forms (JSON, the paper's
brackets, prose), the bounded retry on a wrong id, refusals, server failures, the context
and the occlusion hint, and the truth it must never read."""

from __future__ import annotations

import json
import logging
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest
from fake_openai_server import FAST_RETRY, FakeOpenAIServer, chat_reply, error_reply

from pipeline.backend_errors import BackendError
from pipeline.marks import draw_marks
from pipeline.reasoning.obstruction import OcclusionConfig
from pipeline.reasoning.openai_reasoner import OpenAIReasoner, OpenAIReasonerConfig
from pipeline.reasoning.vlm_prompt import ReasonerPrompt
from pipeline.records import Mark
from pipeline.stages import ReasonContext, Reasoner
from pipeline.vlm import ModelCallError, VlmSettings
from scenes.camera import Camera, Intrinsics
from scenes.views import Observation

FAKE_KEY = "sk-test-REASONKEY-0123456789abcdef"
W, H = 96, 72
MARKS = [Mark(1, (12.0, 12.0), ""), Mark(2, (40.0, 20.0), "mug"), Mark(3, (70.0, 30.0), ""),
         Mark(4, (30.0, 55.0), "box"), Mark(5, (80.0, 60.0), "")]


class NoTruth:
    """Stands in for ``obs.truth``: any use of it fails the test."""

    def __getattr__(self, name: str) -> object:
        raise AssertionError(f"the reasoner read obs.truth.{name}")

    def __bool__(self) -> bool:
        raise AssertionError("the reasoner tested obs.truth")


@dataclass(frozen=True)
class GuardedContext(ReasonContext):
    """A reasoning context whose simulator-truth field may not be read."""

    def __getattribute__(self, name: str) -> object:
        assert name != "target_instance", "the reasoner read context.target_instance"
        return super().__getattribute__(name)


def observation(truth: object = None) -> Observation:
    rgb = np.random.default_rng(3).integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.55, np.float32)
    depth[:, : W // 2] = 0.50  # the left half lies 5 cm above the right half
    cam = Camera.looking_down(Intrinsics(W, H, 80.0, 80.0, W / 2, H / 2), np.zeros(3), 0.55)
    return Observation(rgb, depth, cam, truth)  # type: ignore[arg-type]


@pytest.fixture
def server() -> Iterator[FakeOpenAIServer]:
    with FakeOpenAIServer() as s:
        yield s


@pytest.fixture
def obs() -> Observation:
    return observation()


@pytest.fixture
def marked(obs: Observation) -> np.ndarray:
    return draw_marks(obs.rgb, MARKS)


def reasoner(server: FakeOpenAIServer, config: OpenAIReasonerConfig | None = None,
             **kw: object) -> OpenAIReasoner:
    kw = {"timeout_s": 2.0, "max_retries": 1, **kw}
    s = VlmSettings(base_url=server.base_url, api_key=FAKE_KEY, **kw)  # type: ignore[arg-type]
    return OpenAIReasoner(s, config)


def answer(mark_id: int | None, *, status: str = "ok", class_name: str = "blue box",
           is_target: bool = False, target_id: int | None = 2,
           rationale: str = "the box lies on the mug") -> str:
    return json.dumps({"status": status, "mark_id": mark_id, "class_name": class_name,
                       "is_target": is_target, "target_id": target_id, "rationale": rationale})


def test_it_is_a_reasoner_named_openai_with_the_papers_sampling() -> None:
    r = OpenAIReasoner()
    assert isinstance(r, Reasoner) and r.name == "openai"
    s = r.settings
    assert (s.model, s.temperature, s.seed, s.max_tokens) == ("gpt-4o", 0.0, 0, 713)


def test_a_json_answer_and_what_the_request_carries(server, obs, marked) -> None:
    server.script(chat_reply(answer(4), prompt_tokens=900, completion_tokens=30))
    r = reasoner(server)
    d = r.decide(obs, marked, MARKS, "the red mug", ReasonContext())
    assert d.ok and (d.mark_id, d.class_name, d.is_target, d.target_id) == (4, "blue box", False, 2)
    assert d.rationale.startswith("remove obstacle 4: the box lies on the mug")
    assert d.raw == answer(4)
    (req,) = server.requests
    b = req.body
    assert (b["model"], b["temperature"], b["seed"], b["max_tokens"]) == ("gpt-4o", 0.0, 0, 713)
    rf = b["response_format"]
    assert rf["type"] == "json_schema" and rf["json_schema"]["strict"] is True
    props = rf["json_schema"]["schema"]["properties"]
    assert props["mark_id"]["type"] == ["integer", "null"]
    assert props["is_target"]["type"] == "boolean"
    assert set(rf["json_schema"]["schema"]["required"]) == set(props)
    system, user = req.texts()
    assert b["messages"][0]["role"] == "system"
    for words in ("parallel gripper", "Objective", "free", "pick object ID",
                  "remove obstacle ID", "JSON object"):
        assert words in system, words
    assert user.splitlines()[0] == "Grasp the red mug"
    assert "The IDs drawn in the image are 1..5." in user
    (sent,) = req.images()
    assert np.array_equal(sent, marked) and not np.array_equal(sent, obs.rgb)
    (call,) = r.last_calls
    assert (call.prompt_tokens, call.completion_tokens) == (900, 30) and call.latency_s > 0
    assert call.request.schema_name == "grasp_decision"


def test_the_papers_bracket_answer(server, obs, marked) -> None:
    server.script(chat_reply("remove obstacle [3, green can]"), chat_reply("[2, white mug]"))
    r = reasoner(server, OpenAIReasonerConfig(answer_format="bracket"))
    d = r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert (d.mark_id, d.class_name, d.is_target, d.target_id) == (3, "green can", False, None)
    assert "response_format" not in server.requests[0].body
    assert "[ID, colour class]" in server.requests[0].texts()[0]
    d = r.decide(obs, marked, MARKS, "the mug", ReasonContext())  # no action said: the target
    assert (d.mark_id, d.is_target, d.target_id) == (2, True, 2)
    assert "did not say whether it is the target" in d.rationale


@pytest.mark.parametrize(("text", "mark_id", "is_target"), [
    ("I would pick object 2, the mug is free.", 2, True),
    ("The mug (5) is covered by the box, so: remove obstacle 4.", 4, False),
    ("ID 3", 3, True),
])
def test_prose_answers(server, obs, marked, text, mark_id, is_target) -> None:
    server.script(chat_reply(text))
    d = reasoner(server).decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert (d.mark_id, d.is_target, d.status) == (mark_id, is_target, "ok")
    assert d.raw == text
    assert d.class_name == {2: "mug", 3: "", 4: "box"}[mark_id]  # the mark's label, if any


def test_a_wrong_id_is_retried_once_with_what_was_wrong(server, obs, marked) -> None:
    server.script(chat_reply(answer(7)), chat_reply(answer(3)))
    r = reasoner(server)
    d = r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert d.ok and d.mark_id == 3 and "after a retry: 7 is not a drawn mark" in d.rationale
    first, second = server.requests
    assert "Your answer cannot be used" not in " ".join(first.texts())
    msgs = second.body["messages"]
    assert [m["role"] for m in msgs] == ["system", "user", "assistant", "user"]
    assert msgs[2]["content"] == answer(7)
    assert "7 is not a drawn mark; the marks are 1..5" in msgs[3]["content"]
    assert second.images() and np.array_equal(second.images()[0], marked)
    assert len(r.last_calls) == 2
    assert r.last_calls[1].request.followups[0] == ("assistant", answer(7))
    assert answer(7) in d.raw and answer(3) in d.raw


def test_a_wrong_id_twice_is_unparseable(server, obs, marked) -> None:
    server.script(chat_reply(answer(7)), chat_reply("I choose object 9."))
    r = reasoner(server)
    d = r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert d.status == "unparseable" and d.mark_id is None and not d.ok
    assert "7 is not a drawn mark" in d.rationale and "9 is not a drawn mark" in d.rationale
    assert "after one retry" in d.rationale
    assert answer(7) in d.raw and "I choose object 9." in d.raw
    assert len(server.requests) == 2 and len(r.last_calls) == 2 and server.pending == 0


def test_an_unreadable_answer_is_retried_too(server, obs, marked) -> None:
    server.script(chat_reply("Objects 1 and 2 both look like mugs."), chat_reply("pick object 2"))
    d = reasoner(server).decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert d.ok and d.mark_id == 2
    assert "names several objects (1, 2)" in server.requests[1].messages[3]["content"]


@pytest.mark.parametrize("reply", [chat_reply(None, refusal="I'm sorry, I can't help."),
                                   chat_reply("  ", finish_reason="length")])
def test_a_refusal_or_empty_answer_is_unparseable_at_once(server, obs, marked, reply) -> None:
    server.script(reply)
    d = reasoner(server).decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert d.status == "unparseable" and d.mark_id is None and len(server.requests) == 1
    if reply.body["choices"][0]["message"]["refusal"]:
        assert d.raw == "I'm sorry, I can't help." and "refused" in d.rationale
    else:
        assert "empty answer (finish_reason length)" in d.rationale


def test_not_found_and_ambiguous(server, obs, marked) -> None:
    server.script(chat_reply(answer(None, status="not_found", class_name="banana",
                                    rationale="no banana in the bin")),
                  chat_reply(answer(None, status="ambiguous", class_name="mug")))
    r = reasoner(server)
    d = r.decide(obs, marked, MARKS, "the banana", ReasonContext())
    assert (d.status, d.mark_id, d.class_name) == ("not_found", None, "banana")
    assert "no banana in the bin" in d.rationale
    d = r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert (d.status, d.mark_id) == ("ambiguous", None)


def test_no_call_for_an_empty_instruction_or_no_marks(server, obs, marked) -> None:
    r = reasoner(server)
    assert r.decide(obs, marked, MARKS, "   ", ReasonContext()).status == "invalid_instruction"
    assert r.decide(obs, marked, MARKS, "x" * 400, ReasonContext()).status == "invalid_instruction"
    assert r.decide(obs, marked, [], "the mug", ReasonContext()).status == "not_found"
    assert not server.requests and r.last_calls == []


def test_429_then_success_and_a_timeout(server, obs, marked) -> None:
    server.script(error_reply(429, "slow down", headers=FAST_RETRY), chat_reply(answer(4)))
    r = reasoner(server)
    assert r.decide(obs, marked, MARKS, "the mug", ReasonContext()).mark_id == 4
    assert r.last_calls[0].retries == 1
    server.script(chat_reply("late", delay_s=1.0))
    r = reasoner(server, timeout_s=0.2, max_retries=0)
    with pytest.raises(ModelCallError) as e:
        r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert e.value.kind == "timeout"
    assert len(r.last_calls) == 1 and r.last_calls[0].error_kind == "timeout"


def test_a_server_without_structured_output_is_not_asked_again(server, obs, marked) -> None:
    server.script(error_reply(400, "Unknown field response_format"), chat_reply(answer(4)),
                  chat_reply(answer(3)))
    r = reasoner(server)
    assert r.decide(obs, marked, MARKS, "the mug", ReasonContext()).mark_id == 4
    assert r.last_calls[0].schema_dropped
    assert r.decide(obs, marked, MARKS, "the mug", ReasonContext()).mark_id == 3
    assert ["response_format" in q.body for q in server.requests] == [True, False, False]


def test_the_context_goes_into_the_user_turn(server, obs, marked) -> None:
    server.script(chat_reply(answer(4)))
    ctx = ReasonContext(step=2, removed=("box", "can"), remembered_class="mug",
                        remembered_target=(0.1, 0.2, 0.3))
    reasoner(server).decide(obs, marked, MARKS, "the mug", ctx)
    user = server.requests[0].texts()[1]
    assert "step 3" in user and "box, can" in user and "seen as a mug" in user


def test_an_edited_prompt_is_sent(server, obs, marked) -> None:
    server.script(chat_reply(answer(4)))
    prompt = ReasonerPrompt(setup="SETUP TEXT", objective="", reasoning="LOGIC")
    reasoner(server, OpenAIReasonerConfig(prompt=prompt)).decide(obs, marked, MARKS, "x",
                                                                  ReasonContext())
    system = server.requests[0].texts()[0]
    assert system.startswith("SETUP TEXT\n\nLOGIC\n\nActions:")


def test_the_occlusion_hint_reads_the_given_graph_only_when_asked(server, marked) -> None:
    obs = observation(truth=NoTruth())
    ctx = GuardedContext(occlusion_graph=[(3, 5), (2, 5), (4, 2), (9, 1), (1, 1), "junk"],
                         target_instance=17)
    server.script(chat_reply(answer(4)), chat_reply(answer(4)))
    reasoner(server, OpenAIReasonerConfig(occlusion_hint=True)).decide(obs, marked, MARKS,
                                                                       "the mug", ctx)
    user = server.requests[0].texts()[1]
    assert "Estimated from the depth image" in user
    assert "2 lies on 5; 3 lies on 5; 4 lies on 2" in user and "9" not in user
    assert "Nothing lies on: 1, 3, 4." in user
    reasoner(server).decide(obs, marked, MARKS, "the mug", ctx)  # the option is off
    assert "Estimated" not in server.requests[1].texts()[1]


def test_the_occlusion_hint_estimates_from_depth_and_regions(server, marked) -> None:
    obs = observation(truth=NoTruth())
    left = np.zeros((H, W), bool)
    left[:, : W // 2] = True
    ctx = GuardedContext(regions={1: left, 3: ~left}, target_instance=17)
    server.script(chat_reply(answer(1)))
    rules = OpenAIReasonerConfig(occlusion_hint=True, occlusion=OcclusionConfig(estimator="rules"))
    r = OpenAIReasoner(VlmSettings(base_url=server.base_url, api_key=FAKE_KEY, timeout_s=2.0),
                       rules)
    r.decide(obs, marked, MARKS, "the mug", ctx)
    assert "1 lies on 3" in server.requests[0].texts()[1]


def test_the_occlusion_hint_is_the_learned_estimate_by_default(server) -> None:
    """A toy block on a book, rendered: the hint names the block on the book, as the
    shipped learned estimator (the geometric reasoner's default) sees it."""
    from pipeline.localize import OracleLocalizer
    from pipeline.occlusion.estimator import LearnedOcclusion
    from pipeline.segment import watershed_regions
    from scenes.views import observe
    from tests.scene_builders import Put, stacked_scene

    view = observe(stacked_scene([Put("book", (0.0, 0.0)), Put("toy block", (0.02, 0.01), on=0)]))
    loc = OracleLocalizer()
    marks = loc.locate(Observation.from_view(view))
    mark_of = {inst: m for m, inst in loc.last_instances.items()}
    blind = Observation(view.rgb, view.depth, view.camera, NoTruth())  # type: ignore[arg-type]
    regions = watershed_regions(Observation.from_view(view).without_truth(), marks)
    learned = LearnedOcclusion().estimate(blind.rgb, blind.depth, regions,
                                          blind.camera.intrinsics.fx)
    assert set(learned.edges) == {(mark_of[2], mark_of[1])}
    server.script(chat_reply(answer(mark_of[2])))
    r = OpenAIReasoner.from_options(base_url=server.base_url, api_key=FAKE_KEY, timeout_s=2.0,
                                    occlusion_hint=True)
    assert r.config.occlusion.estimator == "learned"
    r.decide(blind, draw_marks(blind.rgb, marks), marks, "the book",
             GuardedContext(regions=regions, target_instance=1))
    assert f"{mark_of[2]} lies on {mark_of[1]}" in server.requests[0].texts()[1]
    assert f"{mark_of[1]} lies on {mark_of[2]}" not in server.requests[0].texts()[1]
    rules = OpenAIReasoner.from_options(api_key=FAKE_KEY, occlusion={"estimator": "rules"})
    assert rules.config.occlusion == OcclusionConfig(estimator="rules")
    with pytest.raises(BackendError, match="estimator = 'magic': choose one of rules, learned"):
        OpenAIReasoner.from_options(api_key=FAKE_KEY, occlusion={"estimator": "magic"})


def test_the_key_stays_out_of_logs_and_decisions(server, obs, marked, caplog) -> None:
    caplog.set_level(logging.DEBUG)
    server.script(chat_reply(answer(7)), error_reply(500, f"boom {FAKE_KEY}", headers=FAST_RETRY),
                  error_reply(500, f"boom {FAKE_KEY}", headers=FAST_RETRY))
    r = reasoner(server)
    with pytest.raises(ModelCallError) as e:
        r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert e.value.kind == "server_error" and len(r.last_calls) == 2
    texts = [caplog.text, str(e.value), *(json.dumps(c.to_json()) for c in r.last_calls)]
    assert not [t for t in texts if FAKE_KEY in t]


def test_the_registry_factory_splits_settings_from_config(server, obs, marked) -> None:
    from pipeline.vlm import model_calls

    r = OpenAIReasoner.from_options(base_url=server.base_url, model="qwen-vl", api_key=FAKE_KEY,
                                    timeout_s=2.0, occlusion_hint=True, answer_format="bracket")
    assert r.settings.model == "qwen-vl" and r.config.occlusion_hint
    assert r.config.answer_format == "bracket"
    server.script(chat_reply("pick object [2, mug]"))
    r.decide(obs, marked, MARKS, "the mug", ReasonContext())
    assert server.requests[0].body["model"] == "qwen-vl"
    assert model_calls(r, object()) == r.last_calls
    with pytest.raises(ModelCallError, match=r"unknown option\(s\) 'temprature'.*valid: base_url"):
        OpenAIReasoner.from_options(temprature=0.5)
    with pytest.raises(ModelCallError, match="unknown answer_format 'xml'"):
        OpenAIReasoner.from_options(answer_format="xml")


def test_both_model_backends_inside_the_real_step(server) -> None:
    """molmo-api points, the marks are drawn, openai decides: one Pipeline.propose, behind
    the truth firewall, with the calls' records collected for the step."""
    from pipeline.backends import make
    from pipeline.localize.molmo_api import MolmoApiLocalizer
    from pipeline.step import Pipeline
    from pipeline.vlm import model_calls

    loc = MolmoApiLocalizer.from_options(base_url=server.base_url, api_key=FAKE_KEY)
    rea = OpenAIReasoner.from_options(base_url=server.base_url, api_key=FAKE_KEY,
                                      occlusion_hint=True)
    pipe = Pipeline(loc, rea, make("segmenter", "watershed"), make("grasper", "antipodal"))
    server.script(chat_reply('<points x1="25" y1="50" x2="75" y2="50" alt="objects"></points>'),
                  chat_reply(answer(2, class_name="box", is_target=True, target_id=2)))
    obs = observation(truth=NoTruth())
    p = pipe.propose(obs, "the box")
    assert [m.id for m in p.marks] == [1, 2] and p.decision.ok and p.decision.mark_id == 2
    sent = server.requests[1].images()[0]
    assert np.array_equal(sent, p.marked)  # the reasoner saw the marks the step drew
    assert "Estimated from the depth image" in server.requests[1].texts()[1]
    calls = model_calls(loc, rea)
    assert len(calls) == 2 and all(c.ok and c.latency_s > 0 for c in calls)
