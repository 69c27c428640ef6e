"""Model calls recorded with the step and replayed without the model; backends and their
settings from one TOML file."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fake_openai_server import FakeOpenAIServer, Recorded, Reply, chat_reply

from pipeline.backend_config import (
    choice_from_mapping,
    load_backend_config,
    public_options,
    with_flags,
)
from pipeline.backends import BackendChoice, BackendError
from pipeline.evaluation import evaluate_static
from pipeline.vlm import ModelCallError
from pipeline.vlm.replay import CALLS_FILE, CallStore

KEY = "sk-test-replay-0123456789abcdef"


def evaluate_dataset(root, limit=None, choice=None, record_calls=None, replay=None):
    """A static run into a fresh folder (each call its own run)."""
    import tempfile

    out = Path(tempfile.mkdtemp(prefix="run", dir=Path(root).parent))
    return evaluate_static(root, out, choice, limit, record_calls=record_calls, replay=replay)


def _first_mark(_: Recorded) -> Reply:
    return chat_reply(json.dumps({"status": "ok", "mark_id": 1, "class_name": "object",
                                  "is_target": True, "target_id": 1,
                                  "rationale": "mark 1 is free"}))


def _choice(base_url: str) -> BackendChoice:
    return BackendChoice(reasoner="openai", options={
        "reasoner": {"base_url": base_url, "model": "fake-vlm", "api_key": KEY,
                     "max_retries": 0, "timeout_s": 5.0}})


def _rows(report) -> list[tuple]:
    return [(r.scene_id, r.target, r.split, r.predicted, r.rsr, r.ssr, r.status)
            for r in report.rows]


def test_an_evaluation_replays_bit_for_bit_without_the_model(small_dataset, tmp_path) -> None:
    data, _ = small_dataset
    calls = tmp_path / "calls"
    with FakeOpenAIServer(responder=_first_mark) as server:
        recorded = evaluate_dataset(data, limit=4, choice=_choice(server.base_url),
                                    record_calls=calls)
        asked = len(server.requests)
    assert asked == 4 and len(CallStore(calls)) == 4
    text = (calls / CALLS_FILE).read_text()
    assert KEY not in text and "fake-vlm" in text
    # the server is gone: a replay must not need it
    replayed = evaluate_dataset(data, limit=4, choice=_choice(server.base_url), replay=calls)
    assert _rows(replayed) == _rows(recorded)
    assert replayed.table() == recorded.table()


def test_a_request_that_was_never_recorded_is_a_clear_error(small_dataset, tmp_path) -> None:
    data, _ = small_dataset
    calls = tmp_path / "calls"
    with FakeOpenAIServer(responder=_first_mark) as server:
        evaluate_dataset(data, limit=1, choice=_choice(server.base_url), record_calls=calls)
    other = BackendChoice(reasoner="openai", options={
        "reasoner": {"base_url": server.base_url, "model": "another-vlm", "api_key": KEY}})
    with pytest.raises(ModelCallError, match="holds no answer of another-vlm") as err:
        evaluate_dataset(data, limit=1, choice=other, replay=calls)
    assert err.value.kind == "replay"


def test_replay_errors_say_what_to_do(small_dataset, tmp_path) -> None:
    data, _ = small_dataset
    with pytest.raises(ModelCallError, match="no recorded model calls"):
        evaluate_dataset(data, limit=1, choice=_choice("http://127.0.0.1:9/v1"),
                         replay=tmp_path / "empty")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / CALLS_FILE).write_text('{"request": {"model": "m"}}\nnot json\n')
    with pytest.raises(ModelCallError, match=rf"{CALLS_FILE}:1: not a recorded model call"):
        CallStore(bad)
    with pytest.raises(ModelCallError, match="none of the chosen backends calls a model"):
        evaluate_dataset(data, limit=1, replay=bad)


def test_a_step_record_keeps_the_model_calls_without_the_key(tmp_path) -> None:
    from scene_builders import box_scene

    from pipeline.episode import step_record
    from pipeline.records import Outcome, to_jsonable
    from scenes.views import Observation, observe

    obs = Observation.from_view(observe(box_scene([("rubik's cube", 0.055, (0.5, 0.0, 0.03)),
                                                   ("tennis ball", 0.065, (0.45, 0.1, 0.04))])))
    with FakeOpenAIServer(responder=_first_mark) as server:
        pipe = _choice(server.base_url).build()
        p = pipe.propose(obs, "the rubik's cube")
    assert p.decision.mark_id == 1 and len(p.model_calls) == 1
    call = p.model_calls[0]
    assert call.prompt_tokens == 120 and call.latency_s > 0 and call.request.image_sha256
    rec = step_record(0, p, Outcome(executed=False, held=None, placed=False, failure=None,
                                    reason="not executed"), None, "auto", None, None)
    text = json.dumps(to_jsonable(rec))
    assert KEY not in text and '"model_calls"' in text and "fake-vlm" in text


# ---------------------------------------------------------------------- config file


def test_a_config_file_selects_backends_and_their_settings(tmp_path: Path) -> None:
    f = tmp_path / "freegrasp.toml"
    f.write_text('[backends]\nlocalizer = "molmo-api"\nreasoner = "openai"\n\n'
                 '[localizer]\nbase_url = "http://gpu:8000/v1"\n\n'
                 f'[reasoner]\nmodel = "gpt-4o"\napi_key = "{KEY}"\nocclusion_hint = true\n')
    c = load_backend_config(f)
    assert (c.localizer, c.reasoner, c.segmenter) == ("molmo-api", "openai", "watershed")
    pipe = c.build()  # builds without network: the options reach the backends
    assert pipe.reasoner.config.occlusion_hint is True
    assert pipe.reasoner.settings.model == "gpt-4o"
    assert pipe.localizer.settings.base_url == "http://gpu:8000/v1"
    public = json.dumps(public_options(c))
    assert KEY not in public and "gpt-4o" in public
    # a flag overrides the file; a stage switched away drops the file's options for it
    flagged = with_flags(c, reasoner="geometric", localizer=None)
    assert flagged.reasoner == "geometric" and "reasoner" not in flagged.options
    assert flagged.localizer == "molmo-api" and "localizer" in flagged.options


@pytest.mark.parametrize(("data", "message"), [
    ({"backend": {}}, "unknown section"),
    ({"backends": {"planner": "x"}}, "unknown stage"),
    ({"backends": {"reasoner": "gpt-5"}}, "valid: geometric, oracle, openai"),
    ({"backends": "openai"}, "must be a table"),
    ({"reasoner": 3}, r"\[reasoner\] must be a table"),
])
def test_a_bad_config_names_what_is_wrong(data: dict, message: str) -> None:
    with pytest.raises(BackendError, match=message):
        choice_from_mapping(data, "test.toml")


def test_a_config_file_that_is_not_toml_or_missing(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text("[backends\nreasoner = 1\n")
    with pytest.raises(BackendError, match="not valid TOML"):
        load_backend_config(f)
    with pytest.raises(BackendError, match="no such config file"):
        load_backend_config(tmp_path / "missing.toml")


def test_an_unknown_backend_option_lists_the_valid_ones() -> None:
    c = BackendChoice(reasoner="openai", options={"reasoner": {"modle": "gpt-4o"}})
    with pytest.raises(Exception, match="modle") as err:
        c.build()
    assert "model" in str(err.value)
