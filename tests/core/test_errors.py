"""Input errors stay one readable line however long the values they name."""

from __future__ import annotations

import pytest

from sdgdepth_cli.cli.main import describe
from sdgdepth_cli.core.errors import InputError, shorten


@pytest.mark.parametrize("value, shown", [
    ("x" * 10_000_000, f"'{'x' * 80}...' (10000000 characters)"),
    ("a b " * 1000, f"'{'a b ' * 20}...' (4000 characters)"),
    ("it's \"q\" " * 100, "'" + ("it\\'s \"q\" " * 8)[:80] + "...' (1000 characters)"),
])
def test_a_long_quoted_value_shows_its_start_and_length(value, shown):
    error = InputError("m.jsonl:1", f"frame id {value!r} is not a usable file name")
    assert str(error) == f"m.jsonl:1: frame id {shown} is not a usable file name"
    assert error.problem == f"frame id {shown} is not a usable file name"


def test_long_unquoted_values_are_shortened_and_short_ones_kept():
    path = "/data/" + "d" * 300 + "/x.png"
    error = InputError(path, "the frame's map is not a 16-bit PNG")
    assert str(error) == f"/data/{'d' * 74}... ({len(path)} characters): the frame's map is not a 16-bit PNG"
    kept = "/" + "a" * 250 + " it's 'b' and \"c\""
    assert shorten(kept) == kept and shorten(shorten("y" * 1000)) == shorten("y" * 1000)


def test_the_boundary_shortens_what_an_os_error_names():
    code, line = describe(OSError(28, "No space left on device", "z" * 5000))
    assert line == f"Error: {'z' * 80}... (5000 characters): No space left on device"


def test_a_librarys_reason_is_cut_after_a_whole_sentence_or_word() -> None:
    from sdgdepth_cli.core.errors import library_reason

    torch_text = ("PytorchStreamReader failed reading zip archive: failed finding central directory. This is an "
                  "internal miniz error. If you are seeing this error, there is a high likelihood that your "
                  "checkpoint file is corrupted\nmore lines")
    assert library_reason(RuntimeError(torch_text)) == ("PytorchStreamReader failed reading zip archive: failed "
                                                        "finding central directory. This is an internal miniz error.")
    assert library_reason(RuntimeError("short reason\nsecond line")) == "short reason"
    assert library_reason(ValueError("")) == "ValueError"
    assert library_reason(RuntimeError("word " * 60), limit=23) == "word word word word ..."
