"""Progress of the long steps on stderr: a spinner (or a bar, for a counted loop) on a terminal,
one line per finished step (or per count) otherwise; nothing at all when quiet.

A finished step prints ``greenscapes: <what> (<detail>) in <t> s``; a step that fails prints
nothing, so a bad input still gets its one-line error alone.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Iterator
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

    @contextmanager
    def bar(self, what: str, total: int, done: int = 0) -> Iterator[Callable[[int, str], None]]:
        """A bar over ``total`` steps (``done`` of them already, on a resumed run); yields
        ``update(done, text)``. On a terminal: one live bar with the count, ``text`` and the time
        left; otherwise one line ``greenscapes: <what> <done>/<total>: <text>`` per update."""
        if not self.enabled:
            yield lambda done, text: None
            return
        if not self.stream.isatty():
            yield lambda done, text: self.line(f"{what} {done}/{total}: {text}")
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeRemainingColumn
        from rich.progress import Progress as RichProgress

        columns = (TextColumn(what), BarColumn(), MofNCompleteColumn(), TextColumn("{task.fields[text]}"),
                   TimeRemainingColumn())  # fmt: skip
        with RichProgress(*columns, console=Console(file=self.stream), transient=False) as rich_bar:
            task = rich_bar.add_task(what, total=total, completed=done, text="")
            yield lambda done, text: rich_bar.update(task, completed=done, text=text)

    def line(self, text: str) -> None:
        """One progress line (a generation of a long search, say)."""
        if self.enabled:
            print(f"greenscapes: {text}", file=self.stream, flush=True)


#: A Progress that reports nothing, for library calls.
QUIET = Progress(enabled=False)
