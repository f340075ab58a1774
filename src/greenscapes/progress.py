"""Progress of the long steps on stderr: a spinner on a terminal, one line per finished step
otherwise; nothing at all when quiet.

A finished step prints ``greenscapes: <what> (<detail>) in <t> s``; a step that fails prints
nothing, so a bad input still gets its one-line error alone.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TextIO


class Progress:
    """Reports steps on ``stream`` (default stderr) unless ``enabled`` is False."""

    def __init__(self, enabled: bool = True, stream: TextIO | None = None) -> None:
        self.enabled = enabled
        self.stream = sys.stderr if stream is None else stream

    @contextmanager
    def step(self, what: str) -> Iterator[dict[str, str]]:
        """Time one step; the caller may put a ``detail`` into the yielded dict for the line."""
        info: dict[str, str] = {}
        if not self.enabled:
            yield info
            return
        t0 = time.perf_counter()
        if self.stream.isatty():
            from rich.console import Console

            with Console(file=self.stream).status(f"{what} …"):
                yield info
        else:
            yield info
        detail = f" ({info['detail']})" if info.get("detail") else ""
        print(
            f"greenscapes: {what}{detail} in {time.perf_counter() - t0:.1f} s", file=self.stream, flush=True
        )

    def line(self, text: str) -> None:
        """One progress line (a generation of a long search, say)."""
        if self.enabled:
            print(f"greenscapes: {text}", file=self.stream, flush=True)


#: A Progress that reports nothing, for library calls.
QUIET = Progress(enabled=False)
