"""The OpenAI-compatible client against a real local HTTP server (no network): what a
request carries, the record of a call, and every failure as a clear ModelCallError that
never shows the API key."""

from __future__ import annotations

import base64
import hashlib
import json
import logging
import socket
import subprocess
import sys
import time
import traceback
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from fake_openai_server import FAST_RETRY, FakeOpenAIServer, Reply, chat_reply, error_reply

from pipeline.vlm import (
    NO_KEY,
    ModelCall,
    ModelCallError,
    ModelRequest,
    ResponseSchema,
    VlmClient,
    VlmSettings,
    encode_png,
    redact,
)

FAKE_KEY = "sk-test-FAKEKEY-0123456789abcdefXYZ"
SCHEMA = ResponseSchema("answer", {"type": "object", "properties": {"n": {"type": "integer"}},
                                   "required": ["n"], "additionalProperties": False})


@pytest.fixture
def server() -> Iterator[FakeOpenAIServer]:
    with FakeOpenAIServer() as s:
        yield s


@pytest.fixture
def rgb() -> np.ndarray:
    return np.random.default_rng(0).integers(0, 256, (24, 32, 3), dtype=np.uint8)


def settings(server: FakeOpenAIServer, **kw: object) -> VlmSettings:
    kw = {"model": "fake-vlm", "api_key": FAKE_KEY, "timeout_s": 2.0, "max_retries": 1,
          "max_tokens": 64, **kw}
    return VlmSettings(base_url=server.base_url, **kw)  # type: ignore[arg-type]


def closed_port_url() -> str:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}/v1"


# ----------------------------------------------------------------------------- requests


def test_a_request_carries_the_png_the_prompts_sampling_and_schema(server, rgb) -> None:
    server.script(chat_reply('{"n": 3}', prompt_tokens=321, completion_tokens=9))
    with VlmClient(settings(server)) as client:
        call = client.chat("Grasp the mug", rgb, system="You guide a robot.", schema=SCHEMA)
    (req,) = server.requests
    assert req.path == "/v1/chat/completions"
    assert req.headers["authorization"] == f"Bearer {FAKE_KEY}"
    b = req.body
    assert b["model"] == "fake-vlm" and b["temperature"] == 0.0 and b["seed"] == 0
    assert b["max_tokens"] == 64
    assert b["response_format"] == {"type": "json_schema", "json_schema": {
        "name": "answer", "schema": dict(SCHEMA.schema), "strict": True}}
    assert b["messages"][0] == {"role": "system", "content": "You guide a robot."}
    assert req.texts() == ["You guide a robot.", "Grasp the mug"]
    (sent,) = req.images()
    assert np.array_equal(sent, rgb)  # lossless, RGB order kept
    png = base64.b64decode(req.image_urls()[0].split(",", 1)[1])
    # the record
    assert call.ok and call.text == '{"n": 3}' and call.finish_reason == "stop"
    assert (call.prompt_tokens, call.completion_tokens) == (321, 9)
    assert 0 < call.latency_s < 2 and call.retries == 0 and not call.schema_dropped
    r = call.request
    assert r.image_sha256 == hashlib.sha256(png).hexdigest() == \
        hashlib.sha256(encode_png(rgb)).hexdigest()
    assert r.image_size == (32, 24) and r.schema_asked and r.schema_name == "answer"
    assert (r.model, r.temperature, r.seed, r.max_tokens) == ("fake-vlm", 0.0, 0, 64)
    assert r.base_url == server.base_url and call.served_model == "fake-model"
    text = json.dumps(call.to_json())
    assert ModelCall.from_json(json.loads(text)) == call
    assert FAKE_KEY not in text


def test_followups_no_system_no_seed_no_schema(server, rgb) -> None:
    server.script(chat_reply("fine"))
    client = VlmClient(settings(server, seed=None, temperature=0.2))
    call = client.chat("first", rgb, followups=(("assistant", "7"), ("user", "7 is wrong")))
    b = server.requests[0].body
    assert "seed" not in b and "response_format" not in b and b["temperature"] == 0.2
    assert [m["role"] for m in b["messages"]] == ["user", "assistant", "user"]
    assert b["messages"][1:] == [{"role": "assistant", "content": "7"},
                                 {"role": "user", "content": "7 is wrong"}]
    assert call.request.followups == (("assistant", "7"), ("user", "7 is wrong"))
    assert call.request.system is None and not call.request.schema_asked


def test_the_record_round_trips_and_its_fingerprint_ignores_the_url() -> None:
    r = ModelRequest("m", "http://a/v1", "sys", "user", (("assistant", "x"),), "ab" * 32,
                     (640, 480), 0.0, 0, 713, "grasp_decision")
    c = ModelCall(r, "answer", None, "stop", 10, 2, 0.5, 1, True)
    assert ModelCall.from_json(json.loads(json.dumps(c.to_json()))) == c
    moved = ModelRequest(**{**r.__dict__, "base_url": "http://b/v1"})
    assert moved.fingerprint() == r.fingerprint()
    assert ModelRequest(**{**r.__dict__, "user": "other"}).fingerprint() != r.fingerprint()


def test_a_refusal_is_recorded(server, rgb) -> None:
    server.script(chat_reply(None, refusal="I can't help with that."))
    call = VlmClient(settings(server)).chat("x", rgb)
    assert call.ok and call.text is None and call.answer == ""
    assert call.refusal == "I can't help with that."


# ----------------------------------------------------------------------------- keys


def test_the_key_comes_from_the_environment(server, rgb, monkeypatch) -> None:
    monkeypatch.setenv("MY_VLM_KEY", FAKE_KEY + "env")
    server.script(chat_reply("ok"))
    s = settings(server, api_key=None, api_key_env="MY_VLM_KEY")
    assert s.key_source == "env MY_VLM_KEY" and s.problems() == []
    VlmClient(s).chat("x", rgb)
    assert server.requests[0].headers["authorization"] == f"Bearer {FAKE_KEY}env"


def test_a_missing_key_says_how_to_set_one(server, rgb, monkeypatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    s = settings(server, api_key=None)
    assert s.key_source == "missing" and any("OPENAI_API_KEY" in p for p in s.problems())
    with pytest.raises(ModelCallError) as e:
        VlmClient(s).chat("x", rgb)
    msg = str(e.value)
    assert e.value.kind == "missing_key" and "OPENAI_API_KEY" in msg and "export" in msg
    assert "api_key='none'" in msg and e.value.call is not None and not server.requests


def test_a_local_server_takes_the_explicit_no_key(server, rgb, monkeypatch) -> None:
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    server.script(chat_reply("ok"))
    VlmClient(settings(server, api_key=NO_KEY)).chat("x", rgb)
    assert server.requests[0].headers["authorization"] == "Bearer none"
    assert redact("none of them", NO_KEY) == "none of them"  # short keys are not secrets


def test_settings_hide_the_key_and_check_their_values(server) -> None:
    s = settings(server)
    assert FAKE_KEY not in repr(s) and FAKE_KEY not in json.dumps(s.to_json())
    assert FAKE_KEY not in repr(VlmClient(s))
    with pytest.raises(ModelCallError, match=r"timeout_s must be > 0.*max_retries") as e:
        VlmSettings(timeout_s=0, max_retries=-1)
    assert e.value.kind == "bad_settings"
    with pytest.raises(ModelCallError, match="base_url must be an http"):
        VlmSettings(base_url="localhost:8000")
    s = VlmSettings(base_url="http://user:secret@host:8000/v1?api-key=abc")
    assert s.public_base_url == "http://host:8000/v1"


# ----------------------------------------------------------------------------- failures


def test_429_then_success_is_retried_with_backoff(server, rgb) -> None:
    server.script(error_reply(429, "slow down", headers=FAST_RETRY), chat_reply("ok"))
    t0 = time.perf_counter()
    call = VlmClient(settings(server, max_retries=2)).chat("x", rgb)
    assert call.text == "ok" and call.retries == 1 and len(server.requests) == 2
    assert time.perf_counter() - t0 < 2.0


@pytest.mark.parametrize(("status", "kind", "words"), [
    (429, "rate_limited", "rate-limited"), (503, "server_error", "server error")])
def test_persistent_429_and_5xx_fail_after_the_retries(server, rgb, status, kind, words) -> None:
    server.script(*[error_reply(status, "busy", headers=FAST_RETRY)] * 2)
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server, max_retries=1)).chat("x", rgb)
    assert e.value.kind == kind and words in str(e.value) and "1 retries" in str(e.value)
    assert len(server.requests) == 2 and e.value.call is not None
    assert e.value.call.error == str(e.value) and e.value.call.error_kind == kind


def test_a_timeout_names_the_timeout(server, rgb) -> None:
    server.script(chat_reply("late", delay_s=1.5))
    t0 = time.perf_counter()
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server, timeout_s=0.2, max_retries=0)).chat("x", rgb)
    assert e.value.kind == "timeout" and "timeout_s=0.2 s" in str(e.value)
    assert time.perf_counter() - t0 < 1.4
    assert e.value.call is not None and e.value.call.latency_s >= 0.2


def test_a_refused_connection_names_the_base_url(rgb) -> None:
    url = closed_port_url()
    s = VlmSettings(base_url=url, api_key=FAKE_KEY, timeout_s=1.0, max_retries=0)
    with pytest.raises(ModelCallError) as e:
        VlmClient(s).chat("x", rgb)
    assert e.value.kind == "connection" and url in str(e.value) and "running" in str(e.value)


def test_a_malformed_200_body_is_not_json(server, rgb) -> None:
    server.script(Reply(200, b'{"id": "x", "choices": [tru'))
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server)).chat("x", rgb)
    assert e.value.kind == "not_json" and "was not JSON" in str(e.value)


def test_json_that_is_not_a_completion(server, rgb) -> None:
    server.script(Reply(200, {"hello": "world"}), Reply(200, []))
    client = VlmClient(settings(server))
    for _ in range(2):
        with pytest.raises(ModelCallError) as e:
            client.chat("x", rgb)
        assert e.value.kind == "bad_response" and "not a chat completion" in str(e.value)


def test_401_says_the_key_was_refused_and_never_echoes_it(server, rgb) -> None:
    server.script(error_reply(401, f"Incorrect API key provided: {FAKE_KEY}"))
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server)).chat("x", rgb)
    assert e.value.kind == "auth" and "refused the API key" in str(e.value)
    assert "OPENAI_API_KEY" in str(e.value) and FAKE_KEY not in str(e.value)
    assert "[redacted]" in str(e.value) and len(server.requests) == 1  # 401 is not retried


def test_a_server_without_structured_output_is_asked_again_without_it(server, rgb) -> None:
    server.script(error_reply(400, "response_format json_schema is not supported",
                              param="response_format"), chat_reply("n is 3"))
    call = VlmClient(settings(server)).chat("x", rgb, schema=SCHEMA)
    first, second = server.requests
    assert "response_format" in first.body and "response_format" not in second.body
    assert call.text == "n is 3" and call.schema_dropped and call.request.schema_asked


def test_400_without_a_schema_is_a_bad_request(server, rgb) -> None:
    server.script(error_reply(400, "model does not take images"))
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server)).chat("x", rgb)
    assert e.value.kind == "bad_request" and "does not take images" in str(e.value)
    assert len(server.requests) == 1


def test_404_points_at_the_url_and_model(server, rgb) -> None:
    server.script(error_reply(404, "The model `fake-vlm` does not exist"))
    with pytest.raises(ModelCallError) as e:
        VlmClient(settings(server)).chat("x", rgb)
    assert e.value.kind == "not_found" and "/v1" in str(e.value) and "'fake-vlm'" in str(e.value)


def test_a_bad_image_is_refused_before_any_request(server) -> None:
    with pytest.raises(ModelCallError, match=r"\(H, W, 3\).*uint8") as e:
        VlmClient(settings(server)).chat("x", np.zeros((4, 4), np.float32))
    assert e.value.kind == "bad_input" and not server.requests


def test_a_missing_openai_package_says_what_to_install(server, rgb, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "openai", None)  # import openai -> ImportError
    with pytest.raises(ModelCallError, match=r"pip install 'freegrasp\[models\]'") as e:
        VlmClient(settings(server)).chat("x", rgb)
    assert e.value.kind == "missing_package"
    assert any("freegrasp[models]" in p for p in settings(server).problems())


@pytest.mark.slow
def test_the_model_backends_import_without_the_openai_package() -> None:
    code = ("import sys; sys.modules['openai'] = None\n"
            "import pipeline.vlm, pipeline.localize.molmo_points\n"
            "import pipeline.localize.molmo_api, pipeline.reasoning.openai_reasoner\n"
            "pipeline.localize.molmo_api.MolmoApiLocalizer()\n"
            "pipeline.reasoning.openai_reasoner.OpenAIReasoner()\n")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


# ----------------------------------------------------------------------------- the key


def _scenarios(server: FakeOpenAIServer) -> list[tuple[str, Callable[[], object]]]:
    def run(*replies: Reply, **kw: object) -> Callable[[], object]:
        def go() -> object:
            server.script(*replies)
            rgb = np.zeros((8, 8, 3), np.uint8)
            return VlmClient(settings(server, **kw)).chat(f"echo {FAKE_KEY}?", rgb,
                                                          schema=SCHEMA)
        return go

    echo = f"bad key {FAKE_KEY}"
    return [
        ("ok", run(chat_reply(f"the key is {FAKE_KEY}"))),
        ("401", run(error_reply(401, echo))),
        ("429", run(*[error_reply(429, echo, headers=FAST_RETRY)] * 2)),
        ("500", run(*[error_reply(500, echo, headers=FAST_RETRY)] * 2)),
        ("400 twice", run(error_reply(400, echo), error_reply(400, echo))),
        ("not json", run(Reply(200, f"<html>{FAKE_KEY}</html>".encode()))),
        ("timeout", run(chat_reply("late", delay_s=1.0), timeout_s=0.15, max_retries=0)),
    ]


def test_no_log_line_exception_or_record_contains_the_key(server, caplog, capsys) -> None:
    caplog.set_level(logging.DEBUG)
    seen: list[str] = []
    for name, go in _scenarios(server):
        try:
            call = go()
            assert isinstance(call, ModelCall), name
            seen.append(json.dumps(call.to_json()))
        except ModelCallError as err:
            seen += [str(err), repr(err), "".join(traceback.format_exception(err))]
            assert err.call is not None, name
            seen.append(json.dumps(err.call.to_json()))
    out = capsys.readouterr()
    seen += [caplog.text, out.out, out.err]
    assert caplog.text  # the SDK and the client did log
    # the request itself carried the key (in the Authorization header only)
    assert all(r.headers["authorization"] == f"Bearer {FAKE_KEY}" for r in server.requests)
    leaks = [s[:120] for s in seen if FAKE_KEY in s]
    assert leaks == []
