"""Instructions and robot names are untrusted text: from argv (bytes that are not UTF-8 become lone
surrogates under Python's surrogateescape), from the API, or from a dataset's metadata. A
tokenizer fails on lone surrogates only after the model has loaded (and with a traceback), so
they are refused first, by name, as is text longer than any prompt."""

from __future__ import annotations

from dataengine.api import InputError

MAX_TEXT_CHARS = 4096     # the model reads 226 tokens at most; a prompt is a sentence


class TextInputError(InputError):
    """Text that is not a short Unicode string (exit 2)."""


def check_text(value, what: str) -> str:
    """`value` if it is a str of at most MAX_TEXT_CHARS with no lone surrogate; else an error
    naming `what` (an option, a clip's field; "" for none)."""
    what = f"{what}: " if what else ""
    if not isinstance(value, str):
        raise TextInputError(f"{what}expected text, got {type(value).__name__}")
    if len(value) > MAX_TEXT_CHARS:
        raise TextInputError(f"{what}{len(value)} characters, more than {MAX_TEXT_CHARS}")
    for i, ch in enumerate(value):
        if "\ud800" <= ch <= "\udfff":
            raw = f" (byte 0x{ord(ch) - 0xDC00:02x}, not UTF-8)" if "\udc80" <= ch <= "\udcff" else ""
            raise TextInputError(f"{what}not valid Unicode text at character {i}{raw}; "
                                 "expected UTF-8")
    return value
