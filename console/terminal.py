"""Text from users and files, made safe to print on a terminal.

An instruction, a file name or a model's answer may hold control characters: ANSI escape
sequences that recolour, move the cursor or retitle the terminal, carriage returns that
overwrite what was printed, bidirectional overrides that reorder it. :func:`printable`
shows each such character as a visible escape (``\\x1b``, ``\\r``, ``\\u202e``) instead.
"""

from __future__ import annotations

import unicodedata

_NAMED = {"\n": "\\n", "\r": "\\r", "\t": "\\t", "\\": "\\\\"}


def _escape(ch: str) -> str:
    if ch in _NAMED:
        return _NAMED[ch]
    code = ord(ch)
    return f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}" if code < 0x10000 \
        else f"\\U{code:08x}"


def printable(text: object, keep_newlines: bool = False) -> str:
    """``text`` with every character of Unicode's "other" categories (control, format,
    surrogate, private use, unassigned) escaped; newlines kept when ``keep_newlines``. Backslashes are escaped only
    where something else was, so ordinary text prints unchanged."""
    s = str(text)
    if all(unicodedata.category(ch)[0] != "C" or (keep_newlines and ch == "\n") for ch in s):
        return s
    out = []
    for ch in s:
        if keep_newlines and ch == "\n":
            out.append(ch)
        elif ch == "\\" or unicodedata.category(ch)[0] == "C":
            out.append(_escape(ch))
        else:
            out.append(ch)
    return "".join(out)
