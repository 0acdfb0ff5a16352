"""Progress output: a live bar on a terminal only; a log (stdout piped or redirected) gets no
bar frames, just the summary lines the caller writes with progress_line()."""
from __future__ import annotations

import sys

from tqdm import tqdm


def on_terminal(stream=None) -> bool:
    stream = sys.stdout if stream is None else stream
    return bool(getattr(stream, 'isatty', lambda: False)())


def progress_bar(iterable=None, *, enabled: bool = True, file=None, **options) -> tqdm:
    """A tqdm bar on `file` (default stdout) that draws only when it is a terminal; elsewhere a
    silent pass-through of iterable (set_postfix, update and close still work)."""
    file = sys.stdout if file is None else file
    return tqdm(iterable, file=file, disable=not (enabled and on_terminal(file)), **options)


def progress_line(line: str, file=None) -> None:
    """One summary line: above a live bar on a terminal, flushed at once in a log."""
    file = sys.stdout if file is None else file
    tqdm.write(line, file=file)
    file.flush()
