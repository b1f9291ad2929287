"""Progress bars (rich, on stderr) for long runs: the simulation and the renderer."""

from __future__ import annotations

import contextlib
import sys
from typing import Any


def progress_callback(progress: Any, label: str = "cracking", total: int | None = None):
    """(callback or None, context manager) for a ``progress`` argument: None shows a rich bar
    when stderr is a terminal, True always, False never; a callable is used as it is and gets
    (done, total)."""
    if progress is None:
        progress = sys.stderr.isatty()
    if callable(progress):
        return progress, contextlib.nullcontext()
    if not progress:
        return None, contextlib.nullcontext()
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                   console=Console(stderr=True), transient=True)
    task = bar.add_task(label, total=total)

    def cb(i: int, n: int) -> None:
        bar.update(task, completed=i, total=n)

    return cb, bar
