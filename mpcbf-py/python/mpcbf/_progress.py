"""Progress of long jobs (synthesis, compare, roa, Monte Carlo)."""

from __future__ import annotations

import sys
import time
from typing import Callable, Optional, Union

Progress = Callable[[int, int], None]
"""A progress callback: ``progress(done, total)``, called from the thread
that started the job whenever it advanced, and once at the end."""


def progress_printer(what: str, progress: Union[bool, Progress, None]) -> Optional[Progress]:
    """The callback for a ``progress=`` argument: ``True`` prints one line
    on stderr, rewritten in place (``synthesizing: 2/3 (4.1 s)``), ``False``
    or ``None`` nothing, a callable is used as it is."""
    if progress is None or progress is False:
        return None
    if callable(progress):
        return progress
    start = time.monotonic()

    def show(done: int, total: int) -> None:
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r{what}: {done}/{total} ({time.monotonic() - start:.1f} s){end}")
        sys.stderr.flush()

    return show
