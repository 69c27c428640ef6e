"""Reading a folder someone else wrote: a recording copied around for annotation, a run
folder from another machine. Nothing in it is trusted.

* :func:`member`: a file a folder's own index names (``"files": {"rgb": ...}``) resolves,
  symlinks followed, to a regular file inside that folder, or the name is refused. A name
  such as ``../../secret.txt``, an absolute path or a link pointing out of the folder
  never reaches ``open()``.
* :func:`png_header` / :func:`check_png`: the file is the PNG it claims to be (signature,
  ``IHDR``), of the kind its role needs (8-bit colour, 8-bit grey or 16-bit grey) and of
  the recorded size, read from its first 33 bytes.
* :func:`read_json_lines`: a JSON-lines file read line by line with a cap on a line's
  length, so a 200 MB line costs no more memory than the cap; a line that is over the
  cap, not UTF-8, not JSON or not a JSON object is skipped with a warning naming the file
  and line, and the good lines are kept.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from scenes.errors import DatasetError

MAX_LINE_BYTES = 16 * 2**20
"""[bytes] The longest line of a JSON-lines file that is read (a recorded step with its
marks, grasps and model calls is a few hundred kB)."""


class UnsafeFile(DatasetError):
    """A file a recording names lies outside its folder, or is not what it claims."""


def member(folder: Path | str, name: Any, what: str = "a file") -> Path:
    """``folder/name`` as a real path, when ``name`` is a file name that resolves (every
    symlink followed) to an existing regular file inside ``folder``. Otherwise
    :class:`UnsafeFile` saying ``what`` (e.g. ``"PATH step 3's rgb"``) and why."""
    if not isinstance(name, str) or not name.strip() or "\x00" in name:
        raise UnsafeFile(f"{what} is named {name!r}, not a file name")
    root = Path(os.path.realpath(folder))
    path = Path(os.path.realpath(root / name))  # an absolute name replaces root
    if path == root or not path.is_relative_to(root):
        raise UnsafeFile(f"{what} {name!r} lies outside the folder {folder}; a recording "
                         "names only files of its own")
    if not path.exists():
        raise UnsafeFile(f"{what} {name!r} is missing")
    if not path.is_file():
        raise UnsafeFile(f"{what} {name!r} is not a regular file")
    return path


# ----------------------------------------------------------------------------- PNG

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_GREY, _RGB, _RGBA = 0, 2, 6


@dataclass(frozen=True)
class PngHeader:
    """What a PNG's ``IHDR`` chunk says: size [px], bits per sample, colour type (0 grey,
    2 RGB, 6 RGBA, ...)."""

    width: int
    height: int
    bit_depth: int
    colour_type: int


PNG_KINDS: dict[str, tuple[str, int, tuple[int, ...]]] = {
    "rgb": ("an 8-bit colour image", 8, (_RGB, _RGBA)),
    "marked": ("an 8-bit colour image", 8, (_RGB, _RGBA)),
    "depth": ("a 16-bit grey depth image", 16, (_GREY,)),
    "instances": ("a 16-bit grey instance map", 16, (_GREY,)),
    "mask": ("an 8-bit grey mask", 8, (_GREY,)),
}
"""Role of a recorded image -> (what it is, bit depth, colour types) as FreeGrasp writes it."""


def png_header(path: Path) -> PngHeader:
    """The header of the PNG file ``path``; :class:`UnsafeFile` when it is not a PNG."""
    with open(path, "rb") as f:
        head = f.read(33)
    if len(head) < 33 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise UnsafeFile(f"{path}: not a PNG file")
    width, height, bit_depth, colour_type = struct.unpack(">IIBB", head[16:26])
    if width == 0 or height == 0:
        raise UnsafeFile(f"{path}: a PNG of {width} x {height} px")
    return PngHeader(width, height, bit_depth, colour_type)


def check_png(path: Path, role: str, size: tuple[int, int] | None = None) -> PngHeader:
    """``path``'s header, checked to be the kind :data:`PNG_KINDS` gives ``role`` (roles
    it does not list: any PNG) and, given ``size`` (width, height) [px], of that size."""
    h = png_header(path)
    kind = PNG_KINDS.get(role)
    if kind is not None and (h.bit_depth != kind[1] or h.colour_type not in kind[2]):
        raise UnsafeFile(f"{path}: the step's {role} must be {kind[0]}, this PNG has "
                         f"{h.bit_depth}-bit samples of colour type {h.colour_type}")
    if size is not None and (h.width, h.height) != tuple(size):
        raise UnsafeFile(f"{path}: {h.width} x {h.height} px, but the step was recorded at "
                         f"{size[0]} x {size[1]} px")
    return h


# ----------------------------------------------------------------------------- JSON lines


@dataclass
class JsonLines:
    """The JSON objects of a JSON-lines file with their 1-based line numbers, and one
    warning per line that was skipped (a caller may add its own)."""

    objects: list[tuple[int, dict[str, Any]]] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    skipped_lines: list[int] = field(default_factory=list)
    """The line numbers of the lines the reader skipped (its own warnings, in order)."""

    def skip(self, n: int, warning: str) -> None:
        self.skipped_lines.append(n)
        self.warnings.append(warning)


def _lines(f: Any, cap: int) -> Iterator[tuple[int, bytes | None]]:
    """(line number, bytes without the newline) of a binary file; None for a line longer
    than ``cap`` bytes, which is skipped without being held in memory."""
    n = 0
    while True:
        chunk = f.readline(cap + 1)
        if not chunk:
            return
        n += 1
        if len(chunk) <= cap or chunk.endswith(b"\n"):
            yield n, chunk.rstrip(b"\r\n")
            continue
        while chunk and not chunk.endswith(b"\n"):  # the rest of the long line
            chunk = f.readline(1 << 20)
        yield n, None


def read_json_lines(path: Path | str, max_line_bytes: int = MAX_LINE_BYTES) -> JsonLines:
    """The objects of the JSON-lines file ``path`` (blank lines ignored; damaged lines
    skipped with a warning, see the module doc). A file that cannot be opened raises
    :class:`OSError` as ``open()`` does."""
    path = Path(path)
    out = JsonLines()
    import json

    with open(path, "rb") as f:
        for n, raw in _lines(f, max_line_bytes):
            where = f"{path}:{n}"
            if raw is None:
                out.skip(n, f"{where}: longer than {max_line_bytes // 2**20} MiB; "
                                    "line skipped")
                continue
            if not raw.strip():
                continue
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                out.skip(n, f"{where}: not UTF-8 text (byte {err.start + 1}); line "
                                    "skipped")
                continue
            try:
                value = json.loads(text)
            except ValueError as err:
                out.skip(n, f"{where}: not valid JSON ({err}); line skipped")
                continue
            if not isinstance(value, dict):
                out.skip(n, f"{where}: a JSON {_json_kind(value)}, not an object; "
                                    "line skipped")
                continue
            out.objects.append((n, value))
    return out


def _json_kind(value: Any) -> str:
    return {list: "array", str: "string", bool: "boolean", type(None): "null",
            int: "number", float: "number"}.get(type(value), type(value).__name__)
