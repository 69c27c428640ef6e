"""OpenAI-compatible vision-language models: settings, one call, its record.

``VlmClient(VlmSettings(base_url, model, ...)).chat(user, rgb, system=..., schema=...)``
-> :class:`ModelCall` (request with the image's hash, answer, tokens, latency [s]).
Failures raise :class:`ModelCallError` with a ``kind`` and a message that says what to do.
The ``openai`` SDK (the ``models`` extra) is imported on the first call, not here.
"""

from pipeline.vlm.client import ChatModel, ResponseSchema, VlmClient, make_request
from pipeline.vlm.errors import ErrorKind, ModelCallError, redact
from pipeline.vlm.image import encode_png, png_data_url
from pipeline.vlm.record import ModelCall, ModelRequest, Turn, model_calls
from pipeline.vlm.settings import (
    NO_KEY,
    OPENAI_BASE_URL,
    SETTINGS_FIELDS,
    VLLM_BASE_URL,
    VlmSettings,
    public_url,
    split_options,
)

__all__ = [
    "NO_KEY",
    "OPENAI_BASE_URL",
    "SETTINGS_FIELDS",
    "VLLM_BASE_URL",
    "ChatModel",
    "ErrorKind",
    "ModelCall",
    "ModelCallError",
    "ModelRequest",
    "ResponseSchema",
    "Turn",
    "VlmClient",
    "VlmSettings",
    "encode_png",
    "make_request",
    "model_calls",
    "png_data_url",
    "public_url",
    "redact",
    "split_options",
]
