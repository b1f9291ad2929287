"""Progress bars (rich, on stderr) for long runs: the simulation and the renderer."""

from __future__ import annotations

import contextlib
import sys
import time
from typing import Any

#: a bar appears once a run has taken this long (seconds): a quick run is over before a bar
#: would say anything, and rich costs ~50 ms of CPU to import (a tenth of a whole mud run)
BAR_AFTER = 1.0


def progress_callback(progress: Any, label: str = "cracking", total: int | None = None):
    """(callback or None, context manager) for a ``progress`` argument: None shows a rich bar
    when stderr is a terminal, True always, False never; a callable is used as it is and gets
    (done, total). The bar starts :data:`BAR_AFTER` seconds into the run."""
    if progress is None:
        progress = sys.stderr.isatty()
    if callable(progress):
        return progress, contextlib.nullcontext()
    if not progress:
        return None, contextlib.nullcontext()
    bar = _LateBar(label, total)
    return bar.update, bar


class _LateBar:
    """A rich progress bar made (and rich imported) on the first update after BAR_AFTER s."""

    def __init__(self, label: str, total: int | None):
        self.label, self.total = label, total
        self.start = time.monotonic()
        self.bar = self.task = None

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.bar is not None:
            self.bar.__exit__(*exc)

    def update(self, i: int, n: int) -> None:
        if self.bar is None:
            if time.monotonic() - self.start < BAR_AFTER:
                return
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            bar = Progress(TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                           console=Console(stderr=True), transient=True)
            self.task = bar.add_task(self.label, total=self.total)
            bar.__enter__()
            self.bar = bar
        self.bar.update(self.task, completed=i, total=n)
