"""The progress reporter: a live bar on a terminal, plain lines otherwise, nothing when quiet."""

from __future__ import annotations

import io

from greenscapes.progress import Progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_bar_lines_when_not_a_terminal() -> None:
    stream = io.StringIO()
    with Progress(stream=stream).bar("generation", 3, done=1) as update:
        update(2, "best cost 1.5")
        update(3, "best cost 1.2")
    assert stream.getvalue().splitlines() == [
        "greenscapes: generation 2/3: best cost 1.5",
        "greenscapes: generation 3/3: best cost 1.2",
    ]


def test_bar_on_a_terminal_shows_the_count_and_the_text() -> None:
    stream = _Terminal()
    with Progress(stream=stream).bar("generation", 4) as update:
        update(4, "best cost 0.25 (svf 0.1)")
    out = stream.getvalue()
    assert "4/4" in out and "best cost 0.25 (svf 0.1)" in out and "generation" in out
    assert "greenscapes: generation" not in out  # a bar, not the plain lines


def test_bar_silent_when_quiet() -> None:
    stream = _Terminal()
    with Progress(enabled=False, stream=stream).bar("generation", 2) as update:
        update(1, "x")
    assert stream.getvalue() == ""
