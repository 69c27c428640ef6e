"""The ``molmo-api`` localizer against a real local server speaking the OpenAI protocol:
the request (the observation's RGB, the pointing prompt), marks 1..N from v1 and Molmo2
answers, alt texts kept as labels, no points -> no marks, an unreachable server -> a
clear error."""

from __future__ import annotations

import socket
from collections.abc import Iterator

import numpy as np
import pytest
from fake_openai_server import FakeOpenAIServer, chat_reply, error_reply

from pipeline.localize.molmo_api import POINT_PROMPT, MolmoApiConfig, MolmoApiLocalizer
from pipeline.records import Mark
from pipeline.stages import Localizer
from pipeline.vlm import ModelCallError, VlmSettings
from scenes.camera import Camera, Intrinsics
from scenes.views import Observation

FAKE_KEY = "sk-test-MOLMOKEY-abcdef0123456789"
W, H = 64, 48


def tiny_observation(seed: int = 0) -> Observation:
    """A 64 x 48 image, flat depth 0.5 m, a top-down camera; no truth (no rendering)."""
    rgb = np.random.default_rng(seed).integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = np.full((H, W), 0.5, np.float32)
    cam = Camera.looking_down(Intrinsics(W, H, 60.0, 60.0, W / 2, H / 2), np.zeros(3), 0.5)
    return Observation(rgb, depth, cam)


@pytest.fixture
def server() -> Iterator[FakeOpenAIServer]:
    with FakeOpenAIServer() as s:
        yield s


def localizer(server: FakeOpenAIServer, **kw: object) -> MolmoApiLocalizer:
    s = VlmSettings(base_url=server.base_url, model="allenai/Molmo-7B-D-0924", api_key=FAKE_KEY,
                    timeout_s=2.0, max_retries=0, temperature=0.2, max_tokens=1024)
    return MolmoApiLocalizer(s, **kw)  # type: ignore[arg-type]


def test_it_is_a_localizer_named_molmo_api() -> None:
    loc = MolmoApiLocalizer()
    assert isinstance(loc, Localizer) and loc.name == "molmo-api"
    assert loc.settings.temperature == 0.2 and loc.settings.model == "allenai/Molmo-7B-D-0924"
    assert loc.settings.base_url == "http://localhost:8000/v1"


def test_molmo_v1_answer_gives_marks_in_output_order(server) -> None:
    obs = tiny_observation()
    server.script(chat_reply(
        'Sure. <points x1="25" y1="50" x2="75.0" y2="25" alt="objects">objects</points> and '
        '<point x="50" y="90" alt="red mug">red mug</point>', prompt_tokens=600,
        completion_tokens=40))
    loc = localizer(server)
    marks = loc.locate(obs)
    assert marks == [Mark(1, (16.0, 24.0), ""), Mark(2, (48.0, 12.0), ""),
                     Mark(3, (32.0, 43.2), "red mug")]  # "objects" names no class
    (req,) = server.requests
    assert req.texts() == [POINT_PROMPT]  # no system message: Molmo's template has none
    assert req.body["messages"][0]["role"] == "user"
    assert np.array_equal(req.images()[0], obs.rgb)
    assert req.body["temperature"] == 0.2 and req.body["seed"] == 0
    assert "response_format" not in req.body
    call = loc.last_call
    assert call is not None and call.ok and call.prompt_tokens == 600
    assert call.request.image_size == (W, H) and call.latency_s > 0
    assert loc.last_parse is not None and loc.last_parse.tags == 2


def test_molmo2_answer_and_an_edited_prompt(server) -> None:
    server.script(chat_reply('<points coords="1 1 500 500 2 250 750 3 251 751" alt="can">can'
                             '</points>'))
    loc = localizer(server, prompt="Point to every can in the tray.")
    marks = loc.locate(tiny_observation())
    assert [m.id for m in marks] == [1, 2]  # the third point repeats the second
    assert marks[0].uv == pytest.approx((32.0, 24.0)) and marks[1].uv == pytest.approx((16.0, 36.0))
    assert {m.label for m in marks} == {"can"}
    assert server.requests[0].texts() == ["Point to every can in the tray."]
    assert loc.last_parse is not None and loc.last_parse.merged == 1


def test_no_points_is_no_marks_not_an_error(server) -> None:
    server.script(chat_reply("There are none."), chat_reply(None, refusal="no"),
                  chat_reply('<point x="150" y="20">off</point>'))
    loc = localizer(server)
    for _ in range(3):
        assert loc.locate(tiny_observation()) == []
        assert loc.last_call is not None and loc.last_call.ok
    assert loc.last_parse is not None and loc.last_parse.outside == 1


def test_max_marks_keeps_the_first_ones(server) -> None:
    tags = "".join(f'<point x="{5 + 9 * i}" y="50">o</point>' for i in range(10))
    server.script(chat_reply(tags))
    marks = localizer(server, config=MolmoApiConfig(max_marks=4)).locate(tiny_observation())
    assert [m.id for m in marks] == [1, 2, 3, 4] and marks[0].uv == pytest.approx((3.2, 24.0))


def test_an_unreachable_server_is_a_clear_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        url = f"http://127.0.0.1:{s.getsockname()[1]}/v1"
    loc = MolmoApiLocalizer(VlmSettings(base_url=url, api_key=FAKE_KEY, timeout_s=1.0,
                                        max_retries=0))
    with pytest.raises(ModelCallError) as e:
        loc.locate(tiny_observation())
    assert e.value.kind == "connection" and url in str(e.value)
    assert loc.last_call is not None and loc.last_call.error_kind == "connection"


def test_a_refused_key_is_a_clear_error(server) -> None:
    server.script(error_reply(401, "invalid key"))
    with pytest.raises(ModelCallError, match="refused the API key") as e:
        localizer(server).locate(tiny_observation())
    assert FAKE_KEY not in str(e.value)


def test_the_registry_factory_keeps_molmos_defaults() -> None:
    loc = MolmoApiLocalizer.from_options(model="allenai/Molmo2-8B", prompt="Point to the cans.",
                                         max_marks=10)
    s = loc.settings
    assert (s.model, s.base_url, s.temperature, s.max_tokens) == (
        "allenai/Molmo2-8B", "http://localhost:8000/v1", 0.2, 1024)
    assert loc.config.prompt == "Point to the cans." and loc.config.max_marks == 10
    with pytest.raises(ModelCallError, match="unknown option"):
        MolmoApiLocalizer.from_options(promt="x")
